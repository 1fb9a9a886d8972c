#include "client/volume/volume.h"

#include <sys/stat.h>
#include <zlib.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <new>
#include <optional>

namespace cvbar {
namespace {

// NIfTI-1 header field offsets (nifti1.h), 348 bytes in all.
constexpr int kHeaderBytes = 348;
constexpr int kOffDim = 40;
constexpr int kOffDatatype = 70;
constexpr int kOffBitpix = 72;
constexpr int kOffPixdim = 76;
constexpr int kOffVoxOffset = 108;
constexpr int kOffSclSlope = 112;
constexpr int kOffSclInter = 116;
constexpr int kOffXyztUnits = 123;
constexpr int kOffQformCode = 252;
constexpr int kOffSformCode = 254;
constexpr int kOffQuatern = 256;
constexpr int kOffSrow = 280;
constexpr int kOffMagic = 344;

constexpr int kDtU8 = 2, kDtI16 = 4, kDtF32 = 16, kDtRgb24 = 128, kDtU16 = 512, kDtRgba32 = 2304;

bool IsColour(VoxelType type) { return type == VoxelType::kRgb8 || type == VoxelType::kRgba8; }

// A colour volume from its packed bytes (RGB or RGBA, i fastest): colour
// kept as is, the scalar is alpha or, for RGB, the luma. No windowing: the
// bytes are already display values.
Volume ColourVolume(const std::vector<uint8_t>& bytes, size_t n, VoxelType type,
                    const std::array<int, 3>& dims, const Eigen::Vector3d& spacing) {
  Volume v;
  v.dims = dims;
  v.spacing_m = spacing;
  v.voxels.resize(n);
  v.rgba.resize(4 * n);
  const int step = VoxelTypeBytes(type);
  const uint8_t* p = bytes.data();
  for (size_t i = 0; i < n; ++i, p += step) {
    const uint8_t s =
        type == VoxelType::kRgba8
            ? p[3]
            : static_cast<uint8_t>((299 * p[0] + 587 * p[1] + 114 * p[2] + 500) / 1000);
    v.rgba[4 * i] = p[0];
    v.rgba[4 * i + 1] = p[1];
    v.rgba[4 * i + 2] = p[2];
    v.rgba[4 * i + 3] = s;
    v.voxels[i] = s;
  }
  v.window_low = 0;
  v.window_high = 255;
  return v;
}

std::string DatatypeName(int dt) {
  switch (dt) {
    case 1:
      return "binary";
    case 8:
      return "int32";
    case 32:
      return "complex64";
    case 64:
      return "float64";
    case 128:
      return "rgb24";
    case 256:
      return "int8";
    case 768:
      return "uint32";
    case 1024:
      return "int64";
    case 1280:
      return "uint64";
    case 1536:
      return "float128";
    case 1792:
      return "complex128";
    case 2304:
      return "rgba32";
    default:
      return "unknown";
  }
}

// A gzFile that closes itself; zlib reads plain files transparently.
class GzReader {
 public:
  explicit GzReader(const std::string& path) : file_(gzopen(path.c_str(), "rb")) {
    if (file_) gzbuffer(file_, 1 << 18);
  }
  ~GzReader() {
    if (file_) gzclose(file_);
  }
  bool ok() const { return file_ != nullptr; }
  // Reads up to n bytes and returns the count read; a zlib error (a cut
  // or corrupt .gz stream) ends the read early and sets failed().
  int64_t Read(void* dst, int64_t n) {
    int64_t done = 0;
    auto* out = static_cast<uint8_t*>(dst);
    while (done < n) {
      unsigned chunk = static_cast<unsigned>(std::min<int64_t>(n - done, 1 << 30));
      int got = gzread(file_, out + done, chunk);
      if (got < 0) {
        failed_ = true;
        break;
      }
      if (got == 0) break;
      done += got;
    }
    return done;
  }
  bool failed() const { return failed_; }
  std::string Error() {
    int code = 0;
    const char* msg = gzerror(file_, &code);
    return msg ? msg : "read error";
  }

 private:
  gzFile file_;
  bool failed_ = false;
};

template <typename T>
T Load(const uint8_t* p, bool swap) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  if (swap) {
    uint8_t b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    std::reverse(b, b + sizeof(T));
    std::memcpy(&v, b, sizeof(T));
  }
  return v;
}

// Decodes n voxels of `type` (file byte order: `swap` when it differs from
// the host) to floats through value = slope * raw + inter.
std::vector<float> Decode(const std::vector<uint8_t>& bytes, size_t n, VoxelType type, bool swap,
                          double slope, double inter) {
  std::vector<float> out(n);
  const uint8_t* p = bytes.data();
  const int step = VoxelTypeBytes(type);
  for (size_t i = 0; i < n; ++i, p += step) {
    double raw = 0;
    switch (type) {
      case VoxelType::kU8:
        raw = *p;
        break;
      case VoxelType::kI16:
        raw = Load<int16_t>(p, swap);
        break;
      case VoxelType::kU16:
        raw = Load<uint16_t>(p, swap);
        break;
      case VoxelType::kF32:
        raw = Load<float>(p, swap);
        break;
      case VoxelType::kRgb8:  // colour never reaches Decode (ColourVolume)
      case VoxelType::kRgba8:
        raw = p[0];
        break;
    }
    out[i] = static_cast<float>(slope * raw + inter);
  }
  return out;
}

// What a volume file can hold, known before any header field is trusted:
// its size on disk and whether it is gzip (zlib reads both through GzReader).
struct FileFacts {
  int64_t size = 0;
  bool gzip = false;
  // Upper bound on the bytes reading it can deliver: the size itself, or for
  // gzip the most deflate can inflate that many bytes to (1032:1 at best).
  int64_t max_content() const { return gzip ? size * 1032 + 1024 : size; }
};

Result<FileFacts> Inspect(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) {
    return NotFound(path + ": cannot open: " + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode)) return InvalidArgument(path + ": not a regular file");
  FileFacts f;
  f.size = st.st_size;
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound(path + ": cannot open: " + std::strerror(errno));
  unsigned char magic[2] = {0, 0};
  in.read(reinterpret_cast<char*>(magic), 2);
  f.gzip = in.gcount() == 2 && magic[0] == 0x1f && magic[1] == 0x8b;
  return f;
}

// "1e+30", "nan", "352": a float header field as a user would write it.
std::string FloatText(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", x);
  return buf;
}

// Reads exactly `bytes` voxel bytes. For a gzip stream the buffer grows only
// as data arrives (never past `bytes`), so a header that lies about its size
// costs no more memory than the stream really holds.
Result<std::vector<uint8_t>> ReadVoxelBytes(GzReader& in, const std::string& path, size_t bytes,
                                            bool grow) {
  constexpr size_t kChunk = size_t{16} << 20;
  std::vector<uint8_t> data;
  size_t got = 0;
  if (!grow) data.resize(bytes);
  while (got < bytes) {
    const size_t want = std::min(kChunk, bytes - got);
    if (grow) {
      if (got + want > data.capacity()) {
        data.reserve(std::min(bytes, std::max(got + want, 2 * data.capacity())));
      }
      data.resize(got + want);
    }
    const int64_t n = in.Read(data.data() + got, static_cast<int64_t>(want));
    got += static_cast<size_t>(n);
    if (static_cast<size_t>(n) < want) break;
  }
  if (got < bytes) {
    return DataLoss(path + ": truncated: expected " + std::to_string(bytes) + " voxel bytes, got " +
                    std::to_string(got) + " (" + std::to_string(bytes - got) + " missing)" +
                    (in.failed() ? ": " + in.Error() : ""));
  }
  return data;
}

Status Skip(GzReader& in, const std::string& path, int64_t bytes) {
  std::vector<uint8_t> scratch(static_cast<size_t>(std::min<int64_t>(bytes, 1 << 16)));
  while (bytes > 0) {
    int64_t n = std::min<int64_t>(bytes, static_cast<int64_t>(scratch.size()));
    int64_t got = in.Read(scratch.data(), n);
    if (got < n) return DataLoss(path + ": truncated before the first voxel");
    bytes -= n;
  }
  return OkStatus();
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// dims[a] in [1, max_dim]; `field(a)` names the axis ("dim[1]", "raw.dims[0]").
template <typename FieldName>
Status CheckDims(const std::string& path, const std::array<int, 3>& dims, int max_dim,
                 FieldName field) {
  for (int a = 0; a < 3; ++a) {
    if (dims[a] < 1) {
      return InvalidArgument(path + ": " + field(a) + ": " + std::to_string(dims[a]) +
                             " must be >= 1");
    }
    if (dims[a] > max_dim) {
      return InvalidArgument(path + ": " + field(a) + ": " + std::to_string(dims[a]) +
                             " exceeds the 3D image limit " + std::to_string(max_dim));
    }
  }
  return OkStatus();
}

// dims product x bytes per voxel, or nothing on overflow (not reachable with
// dims <= 65536, but a size read from a file is never multiplied unchecked).
std::optional<uint64_t> VoxelBytesOf(const std::array<int, 3>& dims, int bytes_per_voxel) {
  uint64_t n = static_cast<uint64_t>(bytes_per_voxel);
  for (int d : dims) {
    if (__builtin_mul_overflow(n, static_cast<uint64_t>(d), &n)) return std::nullopt;
  }
  if (n > static_cast<uint64_t>(std::numeric_limits<int64_t>::max() / 2)) return std::nullopt;
  return n;
}

}  // namespace

const char* VoxelTypeName(VoxelType type) {
  switch (type) {
    case VoxelType::kU8:
      return "u8";
    case VoxelType::kI16:
      return "i16";
    case VoxelType::kU16:
      return "u16";
    case VoxelType::kF32:
      return "f32";
    case VoxelType::kRgb8:
      return "rgb8";
    case VoxelType::kRgba8:
      return "rgba8";
  }
  return "?";
}

Result<VoxelType> ParseVoxelType(const std::string& name) {
  for (VoxelType t : {VoxelType::kU8, VoxelType::kI16, VoxelType::kU16, VoxelType::kF32,
                      VoxelType::kRgb8, VoxelType::kRgba8}) {
    if (name == VoxelTypeName(t)) return t;
  }
  return InvalidArgument("voxel type '" + name + "': use u8, i16, u16, f32, rgb8 or rgba8");
}

int VoxelTypeBytes(VoxelType type) {
  switch (type) {
    case VoxelType::kU8:
      return 1;
    case VoxelType::kI16:
    case VoxelType::kU16:
      return 2;
    case VoxelType::kF32:
    case VoxelType::kRgba8:
      return 4;
    case VoxelType::kRgb8:
      return 3;
  }
  return 1;
}

Status VolumeLoadOptions::Check() const {
  if (!(low_percentile >= 0 && low_percentile < high_percentile && high_percentile <= 100)) {
    return InvalidArgument(
        "volume_load.low_percentile/high_percentile: need 0 <= low < high <= 100");
  }
  if (max_image_dimension_3d < 1 || max_image_dimension_3d > 65536) {
    return InvalidArgument("volume_load.max_image_dimension_3d: " +
                           std::to_string(max_image_dimension_3d) + " is not in [1, 65536]");
  }
  return OkStatus();
}

Status RawVolumeSpec::Check() const {
  if (path.empty()) return InvalidArgument("raw.path: must not be empty");
  for (int a = 0; a < 3; ++a) {
    if (dims[a] < 1) {
      return InvalidArgument(path + ": raw.dims[" + std::to_string(a) +
                             "]: " + std::to_string(dims[a]) + " must be >= 1");
    }
  }
  if (!(spacing_m.minCoeff() > 0)) return InvalidArgument("raw.spacing: must be > 0");
  if (header_bytes < 0) return InvalidArgument("raw.header_bytes: must be >= 0");
  return OkStatus();
}

Volume NormaliseToU8(const std::vector<float>& values, std::array<int, 3> dims,
                     const Eigen::Vector3d& spacing_m, const VolumeLoadOptions& options,
                     bool keep_16_bits) {
  Volume v;
  v.dims = dims;
  v.spacing_m = spacing_m;
  CVBAR_CHECK(values.size() == v.voxel_count());
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  if (options.window == VolumeLoadOptions::Window::kMinMax) {
    for (float x : values) {
      if (!std::isfinite(x)) continue;
      lo = std::min<double>(lo, x);
      hi = std::max<double>(hi, x);
    }
  } else {
    std::vector<float> finite;
    finite.reserve(values.size());
    for (float x : values)
      if (std::isfinite(x)) finite.push_back(x);
    if (!finite.empty()) {
      auto at = [&](double pct) {
        size_t k = static_cast<size_t>(std::llround(pct / 100.0 * double(finite.size() - 1)));
        std::nth_element(finite.begin(), finite.begin() + k, finite.end());
        return double(finite[k]);
      };
      lo = at(options.low_percentile);
      hi = at(options.high_percentile);
    }
  }
  if (!std::isfinite(lo)) lo = hi = 0;
  if (hi <= lo) hi = lo + 1;  // constant volume: everything maps to 0
  v.window_low = lo;
  v.window_high = hi;
  v.voxels.resize(values.size());
  const double scale = 255.0 / (hi - lo);
  for (size_t i = 0; i < values.size(); ++i) {
    double x = values[i];
    double u = std::isfinite(x) ? (x - lo) * scale : 0.0;
    v.voxels[i] = static_cast<uint8_t>(std::clamp(std::lround(u), 0L, 255L));
  }
  if (keep_16_bits) {
    v.voxels16.resize(values.size());
    const double scale16 = 65535.0 / (hi - lo);
    for (size_t i = 0; i < values.size(); ++i) {
      double x = values[i];
      double u = std::isfinite(x) ? (x - lo) * scale16 : 0.0;
      v.voxels16[i] = static_cast<uint16_t>(std::clamp(std::lround(u), 0L, 65535L));
    }
  }
  return v;
}

namespace {

Result<Volume> LoadNiftiUnguarded(const std::string& path, const VolumeLoadOptions& options) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  CVBAR_ASSIGN_OR_RETURN(const FileFacts facts, Inspect(path));
  GzReader in(path);
  if (!in.ok()) return NotFound(path + ": cannot open: " + std::strerror(errno));
  uint8_t h[kHeaderBytes];
  int64_t got = in.Read(h, kHeaderBytes);
  if (in.failed()) return DataLoss(path + ": " + in.Error());
  if (got < kHeaderBytes) {
    return InvalidArgument(path + ": not a NIfTI-1 file: " + std::to_string(got) +
                           " bytes, shorter than the 348-byte header");
  }
  int32_t size_le = Load<int32_t>(h, false);
  bool swap = false;
  if (size_le != kHeaderBytes) {
    if (Load<int32_t>(h, true) == kHeaderBytes) {
      swap = true;
    } else if (size_le == 540 || Load<int32_t>(h, true) == 540) {
      return Unimplemented(path + ": NIfTI-2 is not supported (only NIfTI-1)");
    } else {
      return InvalidArgument(path + ": not a NIfTI-1 file (sizeof_hdr " + std::to_string(size_le) +
                             ")");
    }
  }
  if (std::memcmp(h + kOffMagic, "ni1\0", 4) == 0) {
    return InvalidArgument(path + ": a two-file NIfTI (.hdr/.img) header; use a single .nii");
  }
  if (std::memcmp(h + kOffMagic, "n+1\0", 4) != 0) {
    return InvalidArgument(path + ": not a NIfTI-1 file (magic is not \"n+1\")");
  }

  int16_t dim[8];
  for (int i = 0; i < 8; ++i) dim[i] = Load<int16_t>(h + kOffDim + 2 * i, swap);
  if (dim[0] < 3 || dim[0] > 7) {
    return InvalidArgument(path + ": dim[0]: " + std::to_string(dim[0]) +
                           " is not in [3, 7] (need a 3D volume)");
  }
  std::array<int, 3> dims = {dim[1], dim[2], dim[3]};
  CVBAR_RETURN_IF_ERROR(CheckDims(path, dims, options.max_image_dimension_3d,
                                  [](int a) { return "dim[" + std::to_string(a + 1) + "]"; }));
  // Higher dimensions (time, components): the first 3D volume is used.

  const int datatype = Load<int16_t>(h + kOffDatatype, swap);
  VoxelType type;
  switch (datatype) {
    case kDtU8:
      type = VoxelType::kU8;
      break;
    case kDtI16:
      type = VoxelType::kI16;
      break;
    case kDtU16:
      type = VoxelType::kU16;
      break;
    case kDtF32:
      type = VoxelType::kF32;
      break;
    case kDtRgb24:
      type = VoxelType::kRgb8;
      break;
    case kDtRgba32:
      type = VoxelType::kRgba8;
      break;
    default:
      return Unimplemented(path + ": datatype " + std::to_string(datatype) + " (" +
                           DatatypeName(datatype) +
                           ") is not supported; use u8, i16, u16, f32, rgb24 or rgba32");
  }
  const int bitpix = Load<int16_t>(h + kOffBitpix, swap);
  if (bitpix != 8 * VoxelTypeBytes(type)) {
    return InvalidArgument(path + ": bitpix: " + std::to_string(bitpix) +
                           " does not match datatype " + std::to_string(datatype) + " (" +
                           VoxelTypeName(type) + ", " + std::to_string(8 * VoxelTypeBytes(type)) +
                           " bits)");
  }

  float pixdim[8];
  for (int i = 0; i < 8; ++i) pixdim[i] = Load<float>(h + kOffPixdim + 4 * i, swap);
  const int space_units = h[kOffXyztUnits] & 0x07;
  double unit_m = 1e-3;                 // NIFTI_UNITS_MM, also assumed when unknown (0)
  if (space_units == 1) unit_m = 1.0;   // NIFTI_UNITS_METER
  if (space_units == 3) unit_m = 1e-6;  // NIFTI_UNITS_MICRON
  Eigen::Vector3d spacing;
  for (int a = 0; a < 3; ++a) {
    double s = std::abs(pixdim[a + 1]);
    if (!(s > 0) || !std::isfinite(s)) {
      return InvalidArgument(path + ": pixdim[" + std::to_string(a + 1) +
                             "] = " + std::to_string(pixdim[a + 1]) + " is not a voxel size");
    }
    spacing[a] = s * unit_m;
  }

  // vox_offset is a float: it is checked to be a whole byte offset inside the
  // file before it becomes an integer (a float -> int cast out of range is UB).
  const float vox_offset_f = Load<float>(h + kOffVoxOffset, swap);
  if (!std::isfinite(vox_offset_f)) {
    return InvalidArgument(path + ": vox_offset: " + FloatText(vox_offset_f) +
                           " is not a finite number");
  }
  if (vox_offset_f < kHeaderBytes) {
    return InvalidArgument(path + ": vox_offset: " + FloatText(vox_offset_f) +
                           " points into the 348-byte header");
  }
  if (static_cast<double>(vox_offset_f) > static_cast<double>(facts.max_content())) {
    return InvalidArgument(path + ": vox_offset: " + FloatText(vox_offset_f) +
                           " is past the end of the file (" +
                           (facts.gzip ? "at most " + std::to_string(facts.max_content()) +
                                             " bytes inflated from " + std::to_string(facts.size)
                                       : std::to_string(facts.size)) +
                           " bytes)");
  }
  if (vox_offset_f != std::floor(vox_offset_f)) {
    return InvalidArgument(path + ": vox_offset: " + FloatText(vox_offset_f) +
                           " is not a whole byte offset");
  }
  const int64_t vox_offset = static_cast<int64_t>(vox_offset_f);
  const std::optional<uint64_t> data_bytes = VoxelBytesOf(dims, VoxelTypeBytes(type));
  if (!data_bytes) return InvalidArgument(path + ": dim[1..3]: the voxel count overflows");
  // Header and voxels must fit in what the file can deliver.
  const uint64_t needed = static_cast<uint64_t>(vox_offset) + *data_bytes;
  if (needed > static_cast<uint64_t>(facts.max_content())) {
    const std::string shape = std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
                              std::to_string(dims[2]) + " " + VoxelTypeName(type);
    if (facts.gzip) {
      return DataLoss(path + ": truncated: vox_offset " + std::to_string(vox_offset) + " + " +
                      std::to_string(*data_bytes) + " voxel bytes (" + shape +
                      ") cannot inflate from a " + std::to_string(facts.size) + "-byte gzip file");
    }
    return DataLoss(path + ": truncated: vox_offset " + std::to_string(vox_offset) + " + " +
                    std::to_string(*data_bytes) + " voxel bytes (" + shape + ") = " +
                    std::to_string(needed) + " bytes, the file has " + std::to_string(facts.size) +
                    " (" + std::to_string(needed - facts.size) + " missing)");
  }
  double slope = Load<float>(h + kOffSclSlope, swap);
  double inter = Load<float>(h + kOffSclInter, swap);
  if (slope == 0 || !std::isfinite(slope)) {  // NIfTI: 0 means "no scaling"
    slope = 1;
    inter = 0;
  }
  if (!std::isfinite(inter)) inter = 0;

  // Orientation: sform if present, else qform, else the identity.
  Eigen::Matrix3d ras_from_index = Eigen::Matrix3d::Identity();
  bool anatomical = false;
  const int qform_code = Load<int16_t>(h + kOffQformCode, swap);
  const int sform_code = Load<int16_t>(h + kOffSformCode, swap);
  if (sform_code > 0) {
    Eigen::Matrix3d m;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) m(r, c) = Load<float>(h + kOffSrow + 16 * r + 4 * c, swap);
    bool good = true;
    for (int c = 0; c < 3; ++c) {
      double n = m.col(c).norm();
      if (!(n > 0))
        good = false;
      else
        m.col(c) /= n;
    }
    if (good) {
      ras_from_index = m;
      anatomical = true;
    }
  } else if (qform_code > 0) {
    double b = Load<float>(h + kOffQuatern, swap), c = Load<float>(h + kOffQuatern + 4, swap),
           d = Load<float>(h + kOffQuatern + 8, swap);
    double a = std::sqrt(std::max(0.0, 1.0 - (b * b + c * c + d * d)));
    Eigen::Quaterniond q(a, b, c, d);
    q.normalize();
    ras_from_index = q.toRotationMatrix();
    if (pixdim[0] < 0) ras_from_index.col(2) *= -1;  // qfac
    anatomical = true;
  }

  CVBAR_RETURN_IF_ERROR(Skip(in, path, vox_offset - kHeaderBytes));
  const size_t n = size_t(dims[0]) * size_t(dims[1]) * size_t(dims[2]);
  CVBAR_ASSIGN_OR_RETURN(std::vector<uint8_t> bytes,
                         ReadVoxelBytes(in, path, *data_bytes, facts.gzip));

  Volume v;
  if (IsColour(type)) {
    v = ColourVolume(bytes, n, type, dims, spacing);
  } else if (type == VoxelType::kU8 && slope == 1 && inter == 0 &&
             options.window == VolumeLoadOptions::Window::kMinMax) {
    // Fast path (the common MRI template case): stretch min..max in integers.
    auto [mn, mx] = std::minmax_element(bytes.begin(), bytes.end());
    int lo = *mn, hi = *mx > *mn ? *mx : *mn + 1;
    v.dims = dims;
    v.spacing_m = spacing;
    v.window_low = lo;
    v.window_high = hi;
    if (lo != 0 || hi != 255) {
      for (uint8_t& x : bytes)
        x = static_cast<uint8_t>(((x - lo) * 255 + (hi - lo) / 2) / (hi - lo));
    }
    v.voxels = std::move(bytes);
  } else {
    v = NormaliseToU8(Decode(bytes, n, type, swap, slope, inter), dims, spacing, options,
                      type != VoxelType::kU8);
  }
  v.ras_from_index = ras_from_index;
  v.anatomical = anatomical;
  v.source_type = type;
  v.source = path;
  return v;
}

Result<Volume> LoadRawVolumeUnguarded(const RawVolumeSpec& spec, const VolumeLoadOptions& options) {
  CVBAR_RETURN_IF_ERROR(spec.Check());
  CVBAR_RETURN_IF_ERROR(options.Check());
  const std::string& path = spec.path;
  CVBAR_RETURN_IF_ERROR(CheckDims(path, spec.dims, options.max_image_dimension_3d,
                                  [](int a) { return "raw.dims[" + std::to_string(a) + "]"; }));
  CVBAR_ASSIGN_OR_RETURN(const FileFacts facts, Inspect(path));
  const std::optional<uint64_t> data_bytes = VoxelBytesOf(spec.dims, VoxelTypeBytes(spec.type));
  if (!data_bytes) return InvalidArgument(path + ": raw.dims: the voxel count overflows");
  if (spec.header_bytes > facts.max_content()) {
    return InvalidArgument(path + ": raw.header_bytes: " + std::to_string(spec.header_bytes) +
                           " is past the end of the file (" + std::to_string(facts.size) +
                           " bytes)");
  }
  const uint64_t needed = static_cast<uint64_t>(spec.header_bytes) + *data_bytes;
  if (needed > static_cast<uint64_t>(facts.max_content())) {
    const std::string shape = std::to_string(spec.dims[0]) + "x" + std::to_string(spec.dims[1]) +
                              "x" + std::to_string(spec.dims[2]) + " " + VoxelTypeName(spec.type);
    if (facts.gzip) {
      return DataLoss(path + ": raw.dims: " + std::to_string(*data_bytes) + " voxel bytes (" +
                      shape + ") cannot inflate from a " + std::to_string(facts.size) +
                      "-byte gzip file");
    }
    return DataLoss(path + ": raw.dims: header_bytes " + std::to_string(spec.header_bytes) + " + " +
                    std::to_string(*data_bytes) + " voxel bytes (" + shape + ") = " +
                    std::to_string(needed) + " bytes, the file has " + std::to_string(facts.size) +
                    " (" + std::to_string(needed - facts.size) + " missing)");
  }
  GzReader in(path);
  if (!in.ok()) return NotFound(path + ": cannot open: " + std::strerror(errno));
  CVBAR_RETURN_IF_ERROR(Skip(in, path, spec.header_bytes));
  const size_t n = size_t(spec.dims[0]) * size_t(spec.dims[1]) * size_t(spec.dims[2]);
  CVBAR_ASSIGN_OR_RETURN(std::vector<uint8_t> bytes,
                         ReadVoxelBytes(in, path, *data_bytes, facts.gzip));
  const bool host_big = std::endian::native == std::endian::big;
  Volume v = IsColour(spec.type)
                 ? ColourVolume(bytes, n, spec.type, spec.dims, spec.spacing_m)
                 : NormaliseToU8(Decode(bytes, n, spec.type, spec.big_endian != host_big, 1.0, 0.0),
                                 spec.dims, spec.spacing_m, options, spec.type != VoxelType::kU8);
  v.source_type = spec.type;
  v.source = spec.path;
  return v;
}

}  // namespace

// A volume that passes every check can still be too big for this machine:
// std::bad_alloc stops here as a Status instead of aborting the process.
Result<Volume> LoadNifti(const std::string& path, const VolumeLoadOptions& options) {
  try {
    return LoadNiftiUnguarded(path, options);
  } catch (const std::bad_alloc&) {
    return ResourceExhausted(path + ": out of memory while loading the volume");
  }
}

Result<Volume> LoadRawVolume(const RawVolumeSpec& spec, const VolumeLoadOptions& options) {
  try {
    return LoadRawVolumeUnguarded(spec, options);
  } catch (const std::bad_alloc&) {
    return ResourceExhausted(spec.path + ": out of memory while loading the volume");
  }
}

Result<Volume> LoadVolume(const std::string& path, const VolumeLoadOptions& options) {
  if (EndsWith(path, ".nii") || EndsWith(path, ".nii.gz")) return LoadNifti(path, options);
  return InvalidArgument(path +
                         ": unknown volume format (want .nii or .nii.gz; raw volumes need "
                         "dims and a voxel type)");
}

}  // namespace cvbar
