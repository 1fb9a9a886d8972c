#include "calib/canvas_file.h"

#include <cctype>
#include <cmath>

#include "calib/opencv_error.h"
#include "server/base/file_util.h"

namespace cvbar {

cv::Mat CanvasCalibration::CornersInWorld() const {
  return (cv::Mat_<double>(4, 3) << x0, y1, 0, x1, y1, 0, x1, y0, 0, x0, y0, 0);
}

// ---- File ----

Status WriteCanvasCalibration(const CanvasCalibration& c, const std::string& path) {
  std::string yaml;
  try {
    cv::FileStorage fs(".yml",
                       cv::FileStorage::WRITE | cv::FileStorage::MEMORY | cv::FileStorage::BASE64);
    fs << "format"
       << "cvbar.canvas.v1";
    // Small values as plain YAML sequences, so a person reads them; the
    // maps as base64 matrices.
    const cv::Mat k = c.CornersInWorld();
    fs << "corners_in_world"
       << "[";
    for (int r = 0; r < 4; ++r)
      fs << "[:" << k.at<double>(r, 0) << k.at<double>(r, 1) << k.at<double>(r, 2) << "]";
    fs << "]";
    fs << "size_m"
       << "[:" << c.width_m() << c.height_m() << "]";
    fs << "pixels_per_metre" << c.pixels_per_metre;
    const int rows = c.projectors.empty() ? 0 : c.projectors[0].canvas_to_projector.rows;
    const int cols = c.projectors.empty() ? 0 : c.projectors[0].canvas_to_projector.cols;
    fs << "grid_cols" << cols << "grid_rows" << rows;
    fs << "projector_count" << static_cast<int>(c.projectors.size());
    fs << "projectors"
       << "[";
    for (const ProjectorCalibration& p : c.projectors) {
      fs << "{"
         << "name" << p.name << "width" << p.width << "height" << p.height;
      fs << "canvas_to_projector" << p.canvas_to_projector << "canvas_valid" << p.canvas_valid;
      fs << "projector_to_canvas" << p.projector_to_canvas << "projector_valid" << p.projector_valid
         << "}";
    }
    fs << "]";
    yaml = fs.releaseAndGetString();
  } catch (const cv::Exception& e) {
    return Internal(path + ": cannot format the YAML: " + OpenCvErrorLine(e));
  }
  return WriteFileAtomic(path, yaml, [](const std::string& written) {
    return LoadCanvasCalibration(written).status();
  });
}

namespace {

// Reads matrix `key` of node after checking its declared rows, cols and
// type (so nothing is allocated from an unchecked size).
Status ReadMat(const cv::FileNode& node, const std::string& where, const std::string& key, int rows,
               int cols, int type, cv::Mat* out) {
  const cv::FileNode n = node[key];
  const std::string at = where + key;
  if (n.empty() || n.isNone()) return DataLoss(at + ": missing");
  if (!n.isMap() || !n["rows"].isInt() || !n["cols"].isInt() || !n["dt"].isString())
    return DataLoss(at + ": not an OpenCV matrix");
  const int r = static_cast<int>(n["rows"]), c = static_cast<int>(n["cols"]);
  const std::string dt = static_cast<std::string>(n["dt"]);
  const std::string want_dt = type == CV_32FC2 ? "2f" : type == CV_64F ? "d" : "u";
  if (dt != want_dt)
    return DataLoss(at + ": element type '" + dt + "', expected '" + want_dt + "'");
  if (r != rows || c != cols)
    return DataLoss(at + ": " + std::to_string(r) + "x" + std::to_string(c) + ", expected " +
                    std::to_string(rows) + "x" + std::to_string(cols));
  try {
    n >> *out;
  } catch (const cv::Exception& e) {
    return DataLoss(at + ": truncated or corrupt data: " + OpenCvErrorLine(e));
  }
  if (out->rows != rows || out->cols != cols || out->type() != type)
    return DataLoss(at + ": truncated or corrupt data");
  return OkStatus();
}

Status ReadInt(const cv::FileNode& node, const std::string& where, const std::string& key, int lo,
               int hi, int* out) {
  const cv::FileNode n = node[key];
  if (n.empty() || n.isNone()) return DataLoss(where + key + ": missing");
  if (!n.isInt()) return DataLoss(where + key + ": not an integer");
  *out = static_cast<int>(n);
  if (*out < lo || *out > hi)
    return DataLoss(where + key + ": " + std::to_string(*out) + " outside [" + std::to_string(lo) +
                    ", " + std::to_string(hi) + "]");
  return OkStatus();
}

// The last "key:" in a YAML text, for a message about a file that does not
// parse (a truncated one ends inside its last key).
std::string LastKey(const std::string& text) {
  size_t end = text.size();
  while (end > 0) {
    const size_t colon = text.rfind(':', end - 1);
    if (colon == std::string::npos) break;
    size_t start = colon;
    while (start > 0 &&
           (std::isalnum(static_cast<unsigned char>(text[start - 1])) || text[start - 1] == '_'))
      --start;
    if (start < colon && std::isalpha(static_cast<unsigned char>(text[start]))) {
      const std::string key = text.substr(start, colon - start);
      // A matrix's own fields: the key of interest is the matrix's.
      if (key != "data" && key != "rows" && key != "cols" && key != "dt") return key;
    }
    if (colon == 0) break;
    end = colon;
  }
  return "?";
}

}  // namespace

// The maps are YAML text, about 26 bytes per projector pixel: two 1024x768
// projectors (41 MB) already pass ReadFile's default 16 MiB. 1 GiB holds eight
// 1920x1200 projectors; the file is read as it grows, never sized ahead.
constexpr size_t kMaxCanvasFileBytes = size_t{1} << 30;

Result<CanvasCalibration> LoadCanvasCalibration(const std::string& path) {
  Result<std::string> text = ReadFile(path, kMaxCanvasFileBytes);
  if (!text.ok()) return text.status();
  CanvasCalibration c;
  try {
    cv::FileStorage fs;
    try {
      fs.open(*text,
              cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
    } catch (const cv::Exception& e) {
      return DataLoss(path + ": " + LastKey(*text) + ": truncated or malformed YAML (" +
                      OpenCvErrorLine(e) + ")");
    }
    if (!fs.isOpened()) return DataLoss(path + ": not an OpenCV YAML file");
    const std::string where = path + ": ";
    const cv::FileNode root = fs.root();
    if (!root["format"].isString() || static_cast<std::string>(root["format"]) != "cvbar.canvas.v1")
      return DataLoss(where + "format: missing or not cvbar.canvas.v1");
    cv::Mat corners(4, 3, CV_64F), size(1, 2, CV_64F);
    const cv::FileNode cn = root["corners_in_world"];
    if (!cn.isSeq() || cn.size() != 4)
      return DataLoss(where + "corners_in_world: missing or not 4 [x, y, z] points");
    for (int r = 0; r < 4; ++r) {
      const cv::FileNode p = cn[r];
      if (!p.isSeq() || p.size() != 3)
        return DataLoss(where + "corners_in_world: missing or not 4 [x, y, z] points");
      for (int k = 0; k < 3; ++k) {
        if (!p[k].isReal() && !p[k].isInt())
          return DataLoss(where + "corners_in_world: not a number");
        corners.at<double>(r, k) = static_cast<double>(p[k]);
      }
    }
    const cv::FileNode sn = root["size_m"];
    if (!sn.isSeq() || sn.size() != 2 || !(sn[0].isReal() || sn[0].isInt()) ||
        !(sn[1].isReal() || sn[1].isInt()))
      return DataLoss(where + "size_m: missing or not [width, height]");
    size.at<double>(0) = static_cast<double>(sn[0]);
    size.at<double>(1) = static_cast<double>(sn[1]);
    if (!root["pixels_per_metre"].isReal())
      return DataLoss(where + "pixels_per_metre: missing or not a number");
    c.pixels_per_metre = static_cast<double>(root["pixels_per_metre"]);
    if (!(c.pixels_per_metre >= 10 && c.pixels_per_metre <= 10000))
      return DataLoss(where + "pixels_per_metre: outside [10, 10000]");
    c.x0 = corners.at<double>(0, 0);
    c.y1 = corners.at<double>(0, 1);
    c.x1 = corners.at<double>(2, 0);
    c.y0 = corners.at<double>(2, 1);
    if (!(c.x1 > c.x0 && c.y1 > c.y0) || std::abs(c.width_m() - size.at<double>(0)) > 1e-9 ||
        std::abs(c.height_m() - size.at<double>(1)) > 1e-9)
      return DataLoss(where + "corners_in_world: not the rectangle of size_m (TL, TR, BR, BL)");
    int cols = 0, rows = 0, count = 0;
    CVBAR_RETURN_IF_ERROR(ReadInt(root, where, "grid_cols", 1, 100000, &cols));
    CVBAR_RETURN_IF_ERROR(ReadInt(root, where, "grid_rows", 1, 100000, &rows));
    CVBAR_RETURN_IF_ERROR(ReadInt(root, where, "projector_count", 1, 16, &count));
    if (std::abs(cols - c.width_m() * c.pixels_per_metre) > 1.5 ||
        std::abs(rows - c.height_m() * c.pixels_per_metre) > 1.5)
      return DataLoss(where + "grid_cols, grid_rows: do not match size_m x pixels_per_metre");
    const cv::FileNode list = root["projectors"];
    if (!list.isSeq()) return DataLoss(where + "projectors: missing or not a sequence");
    if (static_cast<int>(list.size()) != count)
      return DataLoss(where + "projectors: " + std::to_string(list.size()) +
                      " entries, projector_count is " + std::to_string(count));
    for (int i = 0; i < count; ++i) {
      const cv::FileNode n = list[i];
      const std::string at = where + "projectors[" + std::to_string(i) + "].";
      if (!n.isMap()) return DataLoss(at.substr(0, at.size() - 1) + ": not a map");
      ProjectorCalibration p;
      if (!n["name"].isString()) return DataLoss(at + "name: missing or not a string");
      p.name = static_cast<std::string>(n["name"]);
      CVBAR_RETURN_IF_ERROR(ReadInt(n, at, "width", 16, 16384, &p.width));
      CVBAR_RETURN_IF_ERROR(ReadInt(n, at, "height", 16, 16384, &p.height));
      CVBAR_RETURN_IF_ERROR(
          ReadMat(n, at, "canvas_to_projector", rows, cols, CV_32FC2, &p.canvas_to_projector));
      CVBAR_RETURN_IF_ERROR(ReadMat(n, at, "canvas_valid", rows, cols, CV_8U, &p.canvas_valid));
      CVBAR_RETURN_IF_ERROR(ReadMat(n, at, "projector_to_canvas", p.height, p.width, CV_32FC2,
                                    &p.projector_to_canvas));
      CVBAR_RETURN_IF_ERROR(
          ReadMat(n, at, "projector_valid", p.height, p.width, CV_8U, &p.projector_valid));
      c.projectors.push_back(std::move(p));
    }
  } catch (const cv::Exception& e) {
    return DataLoss(path + ": " + LastKey(*text) + ": truncated or malformed (" +
                    OpenCvErrorLine(e) + ")");
  }
  return c;
}

}  // namespace cvbar
