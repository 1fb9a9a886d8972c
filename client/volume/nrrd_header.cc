// The NRRD header (nrrd.h): the text header parsed field by field, each
// field checked, and the data's place and size checked against its file.
#include <Eigen/LU>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <sstream>

#include "client/volume/nrrd.h"
#include "client/volume/volume_file.h"

namespace cvbar {
namespace {

using namespace volume_internal;  // client/volume/volume_file.h

constexpr int64_t kMaxHeaderBytes = int64_t{1} << 20;

std::string Trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\r") - b + 1);
}

std::vector<std::string> Words(const std::string& s) {
  std::istringstream in(s);
  std::vector<std::string> out;
  for (std::string w; in >> w;) out.push_back(w);
  return out;
}

std::optional<int64_t> ParseInt(const std::string& s) {
  if (s.empty()) return std::nullopt;
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (errno != 0 || *end != '\0') return std::nullopt;
  return v;
}

std::optional<double> ParseDouble(const std::string& s) {
  if (s.empty()) return std::nullopt;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (*end != '\0') return std::nullopt;
  return v;
}

// The spec's names for each type (teem's airEnum), one row per type.
std::optional<NrrdType> ParseType(const std::string& s) {
  // clang-format off
  static const std::pair<NrrdType, std::vector<std::string>> kNames[] = {
      {NrrdType::kInt8, {"signed char", "int8", "int8_t"}},
      {NrrdType::kUint8, {"uchar", "unsigned char", "uint8", "uint8_t"}},
      {NrrdType::kInt16, {"short", "short int", "signed short", "signed short int", "int16", "int16_t"}},
      {NrrdType::kUint16, {"ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"}},
      {NrrdType::kInt32, {"int", "signed int", "int32", "int32_t"}},
      {NrrdType::kUint32, {"uint", "unsigned int", "uint32", "uint32_t"}},
      {NrrdType::kInt64, {"longlong", "long long", "long long int", "signed long long",
                          "signed long long int", "int64", "int64_t"}},
      {NrrdType::kUint64, {"ulonglong", "unsigned long long", "unsigned long long int", "uint64",
                           "uint64_t"}},
      {NrrdType::kFloat, {"float"}},
      {NrrdType::kDouble, {"double"}}};
  // clang-format on
  for (const auto& [type, names] : kNames) {
    if (std::find(names.begin(), names.end(), s) != names.end()) return type;
  }
  return std::nullopt;
}

// "(1, 0,0) none (0,1,0)" -> {"(1, 0,0)", "none", "(0,1,0)"}: vectors may hold spaces.
std::vector<std::string> DirectionWords(const std::string& s) {
  std::vector<std::string> out;
  size_t at = 0;
  while (true) {
    at = s.find_first_not_of(" \t", at);
    if (at == std::string::npos) break;
    const size_t end = s[at] == '(' ? s.find(')', at) : s.find_first_of(" \t", at);
    const size_t stop = end == std::string::npos ? s.size() : end + (s[at] == '(' ? 1 : 0);
    out.push_back(s.substr(at, stop - at));
    at = stop;
  }
  return out;
}

// "(1.5,0,-0.25)" -> the vector; nothing when it is not three numbers.
std::optional<Eigen::Vector3d> ParseVector(const std::string& s) {
  if (s.size() < 2 || s.front() != '(' || s.back() != ')') return std::nullopt;
  const std::string body = s.substr(1, s.size() - 2);
  Eigen::Vector3d v;
  size_t at = 0;
  for (int k = 0; k < 3; ++k) {
    const size_t comma = body.find(',', at);
    if ((comma == std::string::npos) != (k == 2)) return std::nullopt;  // exactly 3 numbers
    std::optional<double> x = ParseDouble(Trim(body.substr(at, comma - at)));
    if (!x) return std::nullopt;
    v[k] = *x;
    at = comma + 1;
  }
  return v;
}

// space -> (RAS from space, anatomical); kUnimplemented for time spaces.
Result<std::pair<Eigen::Matrix3d, bool>> ParseSpace(const std::string& path, const std::string& s) {
  Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
  if (s == "right-anterior-superior" || s == "RAS") return std::make_pair(m, true);
  if (s == "left-anterior-superior" || s == "LAS") {
    m(0, 0) = -1;
    return std::make_pair(m, true);
  }
  if (s == "left-posterior-superior" || s == "LPS") {
    m(0, 0) = m(1, 1) = -1;
    return std::make_pair(m, true);
  }
  if (s == "scanner-xyz" || s == "3D-right-handed" || s == "3D-left-handed") {
    return std::make_pair(m, false);
  }
  return Unimplemented(path + ": space: '" + s +
                       "' is not supported (RAS, LAS, LPS, scanner-xyz, 3D-right/left-handed)");
}

Result<double> ParseUnits(const std::string& path, const std::string& value) {
  std::optional<double> unit;
  for (std::string w : Words(value)) {
    if (w.size() >= 2 && w.front() == '"' && w.back() == '"') w = w.substr(1, w.size() - 2);
    double u = 0;
    if (w == "mm")
      u = 1e-3;
    else if (w == "m")
      u = 1;
    else if (w == "cm")
      u = 1e-2;
    else if (w == "um" || w == "\xc2\xb5m")
      u = 1e-6;
    else
      return Unimplemented(path + ": space units: '" + w + "' is not supported (mm, m, cm, um)");
    if (unit && *unit != u) return Unimplemented(path + ": space units: mixed units per axis");
    unit = u;
  }
  return unit.value_or(1e-3);
}

}  // namespace

Result<NrrdHeader> ReadNrrdHeader(const std::string& path, int max_dim) {
  CVBAR_ASSIGN_OR_RETURN(const FileFacts facts, Inspect(path));
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound(path + ": cannot open: " + std::strerror(errno));
  std::string text(static_cast<size_t>(std::min(facts.size, kMaxHeaderBytes)), '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  text.resize(static_cast<size_t>(in.gcount()));

  // Lines up to the first empty one (attached data follows it) or the end.
  std::map<std::string, std::string> fields;
  int64_t data_start = -1;  // after the blank line; -1: the header is the whole file
  size_t at = 0;
  int line_no = 0;
  while (at < text.size()) {
    const size_t nl = text.find('\n', at);
    if (nl == std::string::npos && facts.size > kMaxHeaderBytes) {
      return InvalidArgument(path + ": header: no end within the first 1 MiB");
    }
    std::string line = text.substr(at, nl == std::string::npos ? std::string::npos : nl - at);
    at = nl == std::string::npos ? text.size() : nl + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    ++line_no;
    if (line_no == 1) {
      if (line.size() != 8 || line.compare(0, 7, "NRRD000") != 0 || line[7] < '1' ||
          line[7] > '5') {
        return InvalidArgument(path + ": not a NRRD file (magic '" + line.substr(0, 16) +
                               "', want NRRD0001..NRRD0005)");
      }
      continue;
    }
    if (line.empty()) {
      data_start = static_cast<int64_t>(at);
      break;
    }
    if (line[0] == '#') continue;
    const size_t colon = line.find(": ");
    const size_t kv = line.find(":=");
    if (kv != std::string::npos && (colon == std::string::npos || kv < colon)) continue;
    if (colon == std::string::npos) {
      return InvalidArgument(path + ": line " + std::to_string(line_no) + ": '" +
                             line.substr(0, 40) + "' is not 'field: value'");
    }
    std::string name = line.substr(0, colon);
    for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (name == "datafile") name = "data file";
    if (name == "byteskip") name = "byte skip";
    if (name == "lineskip") name = "line skip";
    fields[name] = Trim(line.substr(colon + 2));
  }
  if (line_no == 0) return InvalidArgument(path + ": not a NRRD file (empty)");
  auto field = [&](const char* name) -> const std::string* {
    auto it = fields.find(name);
    return it == fields.end() ? nullptr : &it->second;
  };
  auto missing = [&](const std::string& name) {
    return InvalidArgument(path + ": " + name + ": missing");
  };

  NrrdHeader h;
  h.path = path;
  const std::string* type = field("type");
  if (!type) return missing("type");
  std::optional<NrrdType> t = ParseType(*type);
  if (!t) {
    return Unimplemented(path + ": type: '" + *type +
                         "' is not supported (int8..uint64, float, double)");
  }
  h.type = *t;

  const std::string* dim_text = field("dimension");
  if (!dim_text) return missing("dimension");
  const std::optional<int64_t> dimension = ParseInt(*dim_text);
  if (!dimension || (*dimension != 3 && *dimension != 4)) {
    return InvalidArgument(path + ": dimension: " + *dim_text +
                           " is not a 3D volume (need 3, or 4 with a size-1 first or last axis)");
  }
  const int dim = static_cast<int>(*dimension);
  const std::string* sizes_text = field("sizes");
  if (!sizes_text) return missing("sizes");
  const std::vector<std::string> sizes_w = Words(*sizes_text);
  if (static_cast<int>(sizes_w.size()) != dim) {
    return InvalidArgument(path + ": sizes: " + std::to_string(sizes_w.size()) +
                           " values for dimension " + std::to_string(dim));
  }
  std::vector<int64_t> sizes(dim);
  for (int a = 0; a < dim; ++a) {
    std::optional<int64_t> s = ParseInt(sizes_w[a]);
    if (!s || *s < 1) {
      return InvalidArgument(path + ": sizes[" + std::to_string(a) + "]: '" + sizes_w[a] +
                             "' is not a voxel count >= 1");
    }
    if (*s > max_dim) {
      return InvalidArgument(path + ": sizes[" + std::to_string(a) + "]: " + sizes_w[a] +
                             " exceeds the 3D image limit " + std::to_string(max_dim));
    }
    sizes[a] = *s;
  }
  // The file axes that are x, y, z (a size-1 4th axis is dropped).
  std::array<int, 3> axis = {0, 1, 2};
  if (dim == 4) {
    if (sizes[0] == 1) {
      axis = {1, 2, 3};
    } else if (sizes[3] != 1) {
      return Unimplemented(path + ": sizes: '" + *sizes_text +
                           "': a 4D volume whose vector or time axis has more than one sample");
    }
  }
  for (int a = 0; a < 3; ++a) h.dims[a] = static_cast<int>(sizes[axis[a]]);
  CVBAR_RETURN_IF_ERROR(CheckDims(path, h.dims, max_dim,
                                  [&](int a) { return "sizes[" + std::to_string(axis[a]) + "]"; }));
  const std::optional<uint64_t> bytes = VoxelBytesOf(h.dims, NrrdTypeBytes(h.type));
  if (!bytes) return InvalidArgument(path + ": sizes: the voxel count overflows");
  h.voxel_bytes = *bytes;

  const std::string* encoding = field("encoding");
  if (!encoding) return missing("encoding");
  if (*encoding == "gzip" || *encoding == "gz") {
    h.gzip = true;
  } else if (*encoding != "raw") {
    return Unimplemented(path + ": encoding: '" + *encoding + "' is not supported (raw, gzip)");
  }
  if (const std::string* endian = field("endian")) {
    if (*endian != "little" && *endian != "big") {
      return InvalidArgument(path + ": endian: '" + *endian + "' is not little or big");
    }
    h.big_endian = *endian == "big";
  } else if (NrrdTypeBytes(h.type) > 1) {
    return InvalidArgument(path + ": endian: missing (needed for " + NrrdTypeName(h.type) + ")");
  }

  // Geometry: space + space directions, else spacings.
  Eigen::Matrix3d ras_from_space = Eigen::Matrix3d::Identity();
  bool anatomical = false;
  if (const std::string* space = field("space")) {
    CVBAR_ASSIGN_OR_RETURN(auto s, ParseSpace(path, *space));
    std::tie(ras_from_space, anatomical) = s;
  } else if (const std::string* sd = field("space dimension")) {
    if (*sd != "3") return Unimplemented(path + ": space dimension: " + *sd + " (need 3)");
  }
  CVBAR_ASSIGN_OR_RETURN(const double unit_m, field("space units")
                                                  ? ParseUnits(path, *field("space units"))
                                                  : Result<double>(1e-3));
  if (const std::string* dirs = field("space directions")) {
    const std::vector<std::string> w = DirectionWords(*dirs);
    if (static_cast<int>(w.size()) != dim) {
      return InvalidArgument(path + ": space directions: " + std::to_string(w.size()) +
                             " entries for dimension " + std::to_string(dim));
    }
    Eigen::Matrix3d m;
    for (int a = 0; a < 3; ++a) {
      const std::string& e = w[axis[a]];
      const std::string name = path + ": space directions: axis " + std::to_string(axis[a]);
      if (e == "none") return InvalidArgument(name + " is 'none' (a spatial axis needs a vector)");
      std::optional<Eigen::Vector3d> v = ParseVector(e);
      if (!v || !v->allFinite()) return InvalidArgument(name + ": '" + e + "' is not (x,y,z)");
      const double n = v->norm();
      if (!(n > 0)) return InvalidArgument(name + ": " + e + " has zero length");
      h.spacing_m[a] = n * unit_m;
      m.col(a) = ras_from_space * (*v / n);
    }
    if (std::abs(m.determinant()) < 1e-6) {
      return InvalidArgument(path + ": space directions: '" + *dirs +
                             "' are linearly dependent (not a 3D grid)");
    }
    h.ras_from_index = m;
    h.anatomical = anatomical;
    if (const std::string* origin = field("space origin")) {
      std::optional<Eigen::Vector3d> o = ParseVector(*origin);
      if (!o || !o->allFinite()) {
        return InvalidArgument(path + ": space origin: '" + *origin + "' is not (x,y,z)");
      }
      h.origin_m = ras_from_space * *o * unit_m;
    }
  } else if (const std::string* sp = field("spacings")) {
    const std::vector<std::string> w = Words(*sp);
    if (static_cast<int>(w.size()) != dim) {
      return InvalidArgument(path + ": spacings: " + std::to_string(w.size()) +
                             " values for dimension " + std::to_string(dim));
    }
    for (int a = 0; a < 3; ++a) {
      std::optional<double> s = ParseDouble(w[axis[a]]);
      if (!s || !(*s > 0) || !std::isfinite(*s)) {
        return InvalidArgument(path + ": spacings[" + std::to_string(axis[a]) + "]: '" +
                               w[axis[a]] + "' is not a voxel size > 0");
      }
      h.spacing_m[a] = *s * 1e-3;  // spacings carry no units: mm, as NIfTI's default
    }
  }

  // Where the data is.
  const std::string* data_file = field("data file");
  if (data_file) {
    if (data_file->rfind("LIST", 0) == 0) {
      return Unimplemented(path +
                           ": data file: the LIST form (one file per slice) is not supported");
    }
    if (Words(*data_file).size() != 1) {
      return Unimplemented(path + ": data file: '" + *data_file +
                           "': the multi-file (%d) form is not supported");
    }
    h.data_path = *data_file;
    if (h.data_path[0] != '/') {
      const size_t slash = path.rfind('/');
      if (slash != std::string::npos) h.data_path = path.substr(0, slash + 1) + h.data_path;
    }
    h.data_offset = 0;
  } else {
    if (data_start < 0) {
      return InvalidArgument(path + ": data file: missing, and no data follows the header");
    }
    h.data_path = path;
    h.data_offset = data_start;
  }
  CVBAR_ASSIGN_OR_RETURN(const FileFacts data, Inspect(h.data_path));
  int64_t line_skip = 0, byte_skip = 0;
  if (const std::string* ls = field("line skip")) {
    std::optional<int64_t> v = ParseInt(*ls);
    if (!v || *v < 0) return InvalidArgument(path + ": line skip: '" + *ls + "' is not >= 0");
    if (*v > 0 && h.gzip) return Unimplemented(path + ": line skip: not supported with gzip");
    line_skip = *v;
  }
  if (const std::string* bs = field("byte skip")) {
    std::optional<int64_t> v = ParseInt(*bs);
    if (!v || *v < -1) return InvalidArgument(path + ": byte skip: '" + *bs + "' is not >= -1");
    if (*v == -1 && h.gzip) return InvalidArgument(path + ": byte skip: -1 needs raw encoding");
    byte_skip = *v;
  }
  if (line_skip > 0) {
    std::ifstream d(h.data_path, std::ios::binary);
    d.seekg(h.data_offset);
    for (int64_t i = 0; i < line_skip; ++i) {
      d.ignore(std::numeric_limits<std::streamsize>::max(), '\n');
      if (!d)
        return DataLoss(h.data_path + ": line skip: " + std::to_string(line_skip) +
                        " is past the end of the file");
    }
    h.data_offset = static_cast<int64_t>(d.tellg());
  }
  const std::string need_text = std::to_string(h.voxel_bytes) + " voxel bytes, " + h.Shape();
  if (!h.gzip) {
    if (byte_skip == -1) {
      if (static_cast<uint64_t>(data.size - h.data_offset) < h.voxel_bytes) {
        return DataLoss(h.data_path + ": has " + std::to_string(data.size - h.data_offset) +
                        " data bytes, needs " + std::to_string(h.voxel_bytes) + " (byte skip -1, " +
                        h.Shape() + ")");
      }
      h.data_offset = data.size - static_cast<int64_t>(h.voxel_bytes);
    } else {
      if (byte_skip > data.size) {
        return DataLoss(h.data_path + ": has " + std::to_string(data.size) +
                        " bytes, byte skip is " + std::to_string(byte_skip));
      }
      h.data_offset += byte_skip;
      const uint64_t needed = static_cast<uint64_t>(h.data_offset) + h.voxel_bytes;
      if (needed > static_cast<uint64_t>(data.size)) {
        return DataLoss(h.data_path + ": has " + std::to_string(data.size) + " bytes, needs " +
                        std::to_string(needed) + " (offset " + std::to_string(h.data_offset) +
                        " + " + need_text + ")");
      }
    }
  } else {
    h.inflated_skip = byte_skip;
    FileFacts stream;
    stream.size = data.size - h.data_offset;
    stream.gzip = true;
    const uint64_t needed = static_cast<uint64_t>(byte_skip) + h.voxel_bytes;
    if (needed > static_cast<uint64_t>(stream.max_content())) {
      return DataLoss(h.data_path + ": has " + std::to_string(stream.size) +
                      " gzip bytes, which cannot inflate to " + std::to_string(needed) +
                      " (byte skip " + std::to_string(byte_skip) + " + " + need_text + ")");
    }
    std::ifstream d(h.data_path, std::ios::binary);
    d.seekg(h.data_offset);
    unsigned char magic[2] = {0, 0};
    d.read(reinterpret_cast<char*>(magic), 2);
    if (d.gcount() != 2 || magic[0] != 0x1f || magic[1] != 0x8b) {
      return InvalidArgument(path + ": encoding: gzip, but the data at byte " +
                             std::to_string(h.data_offset) + " of " + h.data_path +
                             " is not a gzip stream");
    }
  }
  return h;
}

}  // namespace cvbar
