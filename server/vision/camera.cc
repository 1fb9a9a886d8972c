#include "server/vision/camera.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <opencv2/core.hpp>

#include "server/base/file_util.h"

namespace cvbar {

Matrix34d CameraModel::ProjectionMatrix() const {
  Matrix34d Rt;
  return K * camera_from_world.ToMatrix3x4();
}

namespace {

Eigen::Vector2d Distort(const Vector5d& d, const Eigen::Vector2d& n) {
  const double x = n.x(), y = n.y();
  const double r2 = x * x + y * y;
  const double radial = 1 + d[0] * r2 + d[1] * r2 * r2 + d[4] * r2 * r2 * r2;
  return {x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x),
          y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y};
}

}  // namespace

bool CameraModel::Project(const Eigen::Vector3d& point_in_world, Eigen::Vector2d* pixel) const {
  const Eigen::Vector3d p = camera_from_world * point_in_world;
  if (p.z() <= 1e-9) return false;
  Eigen::Vector2d n(p.x() / p.z(), p.y() / p.z());
  if (HasDistortion()) n = Distort(distortion, n);
  *pixel = {K(0, 0) * n.x() + K(0, 1) * n.y() + K(0, 2), K(1, 1) * n.y() + K(1, 2)};
  return true;
}

Eigen::Vector2d CameraModel::UndistortPixel(const Eigen::Vector2d& distorted) const {
  if (!HasDistortion()) return distorted;
  const double fx = K(0, 0), fy = K(1, 1), cx = K(0, 2), cy = K(1, 2), s = K(0, 1);
  const double yn = (distorted.y() - cy) / fy;
  const double xn = (distorted.x() - cx - s * yn) / fx;
  const Eigen::Vector2d target(xn, yn);
  Eigen::Vector2d n = target;
  // Fixed-point iteration, as OpenCV's undistortPoints; converges in a few
  // steps for the moderate distortion of tracking cameras.
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector2d err = Distort(distortion, n) - target;
    n -= err;
    if (err.squaredNorm() < 1e-24) break;
  }
  return {fx * n.x() + s * n.y() + cx, fy * n.y() + cy};
}

Eigen::Matrix3d FundamentalMatrix(const CameraModel& a, const CameraModel& b) {
  const Rigid3d b_from_a = b.camera_from_world * a.camera_from_world.Inverse();
  const Eigen::Vector3d t = b_from_a.translation;
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  const Eigen::Matrix3d E = tx * b_from_a.RotationMatrix();
  return b.K.inverse().transpose() * E * a.K.inverse();
}

CameraModel LookAtCamera(std::string name, int width, int height, double focal_px,
                         const Eigen::Vector3d& centre_in_world,
                         const Eigen::Vector3d& target_in_world,
                         const Eigen::Vector3d& up_in_world) {
  CameraModel cam;
  cam.name = std::move(name);
  cam.width = width;
  cam.height = height;
  cam.K << focal_px, 0, (width - 1) * 0.5, 0, focal_px, (height - 1) * 0.5, 0, 0, 1;
  // Camera axes in the world: z forward, x right, y down.
  const Eigen::Vector3d z = (target_in_world - centre_in_world).normalized();
  const Eigen::Vector3d x = z.cross(up_in_world).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d world_from_camera_R;
  world_from_camera_R.col(0) = x;
  world_from_camera_R.col(1) = y;
  world_from_camera_R.col(2) = z;
  cam.camera_from_world = Rigid3d::FromMatrix(world_from_camera_R, centre_in_world).Inverse();
  return cam;
}

namespace {

Status ReadVector(const YAML::Node& node, const std::string& where, size_t n,
                  std::vector<double>* out) {
  if (!node || !node.IsSequence() || node.size() != n) {
    return InvalidArgument(where + ": expected a list of " + std::to_string(n) + " numbers");
  }
  out->clear();
  for (const auto& v : node) {
    try {
      out->push_back(v.as<double>());
    } catch (const YAML::Exception&) {
      return InvalidArgument(where + ": not a number");
    }
  }
  return OkStatus();
}

}  // namespace

Result<Rig> LoadRig(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    return NotFound(path + ": cannot read rig file");
  } catch (const YAML::Exception& e) {
    return InvalidArgument(path + ": " + e.what());
  }
  const YAML::Node cams = root["cameras"];
  if (!cams || !cams.IsSequence() || cams.size() < 2) {
    return InvalidArgument(path + ": cameras: need a list of at least 2 cameras");
  }
  Rig rig;
  for (size_t i = 0; i < cams.size(); ++i) {
    const YAML::Node c = cams[i];
    const std::string where = path + ": cameras[" + std::to_string(i) + "]";
    CameraModel cam;
    try {
      cam.name = c["name"] ? c["name"].as<std::string>() : "cam" + std::to_string(i);
      if (!c["width"] || !c["height"]) return InvalidArgument(where + ".width/height: missing");
      cam.width = c["width"].as<int>();
      cam.height = c["height"].as<int>();
    } catch (const YAML::Exception&) {
      return InvalidArgument(where + ": name/width/height: wrong type");
    }
    if (cam.width <= 0 || cam.height <= 0) {
      return InvalidArgument(where + ".width/height: must be positive");
    }
    std::vector<double> v;
    CVBAR_RETURN_IF_ERROR(ReadVector(c["K"], where + ".K", 9, &v));
    cam.K = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(v.data());
    if (c["distortion"]) {
      CVBAR_RETURN_IF_ERROR(ReadVector(c["distortion"], where + ".distortion", 5, &v));
      cam.distortion = Eigen::Map<const Vector5d>(v.data());
    }
    const YAML::Node pose = c["camera_from_world"];
    CVBAR_RETURN_IF_ERROR(ReadVector(pose["R"], where + ".camera_from_world.R", 9, &v));
    Eigen::Matrix3d R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(v.data());
    if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-4 || R.determinant() < 0) {
      return InvalidArgument(where + ".camera_from_world.R: not a rotation matrix");
    }
    CVBAR_RETURN_IF_ERROR(ReadVector(pose["t"], where + ".camera_from_world.t", 3, &v));
    cam.camera_from_world = Rigid3d::FromMatrix(R, Eigen::Vector3d(v[0], v[1], v[2]));
    if (pose["q"]) {  // the exact rotation SaveRig wrote, so a rig round-trips bit for bit
      std::vector<double> q;
      CVBAR_RETURN_IF_ERROR(ReadVector(pose["q"], where + ".camera_from_world.q", 4, &q));
      const Eigen::Quaterniond rotation(q[0], q[1], q[2], q[3]);
      if (std::abs(rotation.norm() - 1.0) > 1e-9 ||
          rotation.angularDistance(cam.camera_from_world.rotation) > 1e-6) {
        return InvalidArgument(where + ".camera_from_world.q: not the rotation R describes");
      }
      cam.camera_from_world.rotation = rotation;
    }
    rig.cameras.push_back(std::move(cam));
  }
  return rig;
}

Status SaveRig(const Rig& rig, const std::string& path) {
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::BeginMap << YAML::Key << "cameras" << YAML::Value << YAML::BeginSeq;
  for (const auto& cam : rig.cameras) {
    out << YAML::BeginMap;
    out << YAML::Key << "name" << YAML::Value << cam.name;
    out << YAML::Key << "width" << YAML::Value << cam.width;
    out << YAML::Key << "height" << YAML::Value << cam.height;
    out << YAML::Key << "K" << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) out << cam.K(r, c);
    out << YAML::EndSeq;
    out << YAML::Key << "distortion" << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (int i = 0; i < 5; ++i) out << cam.distortion[i];
    out << YAML::EndSeq;
    out << YAML::Key << "camera_from_world" << YAML::Value << YAML::BeginMap;
    out << YAML::Key << "R" << YAML::Value << YAML::Flow << YAML::BeginSeq;
    const Eigen::Matrix3d R = cam.camera_from_world.RotationMatrix();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) out << R(r, c);
    out << YAML::EndSeq;
    const Eigen::Vector3d t = cam.camera_from_world.translation;
    out << YAML::Key << "t" << YAML::Value << YAML::Flow << YAML::BeginSeq << t.x() << t.y()
        << t.z() << YAML::EndSeq;
    const Eigen::Quaterniond& q = cam.camera_from_world.rotation;
    out << YAML::Key << "q" << YAML::Value << YAML::Flow << YAML::BeginSeq << q.w() << q.x()
        << q.y() << q.z() << YAML::EndSeq;
    out << YAML::EndMap << YAML::EndMap;
  }
  out << YAML::EndSeq << YAML::EndMap;
  // Read back with the real parser before it replaces the old file.
  return WriteFileAtomic(path, std::string(out.c_str()) + "\n",
                         [](const std::string& written) { return LoadRig(written).status(); });
}

namespace {

constexpr int kMaxImageSide = 32768;

// One FileStorage file's keys, every error "<path>: <key>: <what>".
class FileStorageReader {
 public:
  explicit FileStorageReader(std::string path) : path_(std::move(path)) {}

  Status Open() {
    std::ifstream probe(path_);
    if (!probe) return NotFound(path_ + ": cannot read the file");
    try {
      if (!fs_.open(path_, cv::FileStorage::READ))
        return InvalidArgument(path_ + ": not an OpenCV FileStorage file");
      if (!fs_.root().isMap())
        return InvalidArgument(path_ + ": no keys (an empty or truncated file?)");
    } catch (const cv::Exception& e) {
      // A parse error's place and reason are in e.func ("file(11): Missing ':'").
      return InvalidArgument(path_ + ": cannot parse the YAML: " +
                             FirstLine(e.code == cv::Error::StsParseError ? e.func : e.err));
    }
    return OkStatus();
  }

  // A rows x cols matrix; cols_alt (when > 0) is also accepted, and with
  // vector set a 1xN or Nx1 matrix of N = cols or cols_alt.
  Status Matrix(const char* key, int rows, int cols, Eigen::MatrixXd* out, int cols_alt = 0,
                bool vector = false) {
    const cv::FileNode n = Node(key);
    const std::string shape =
        vector
            ? (cols_alt > 0
                   ? "a 1x" + std::to_string(cols) + " or 1x" + std::to_string(cols_alt) + " vector"
                   : "a 1x" + std::to_string(cols) + " vector")
            : "a " + std::to_string(rows) + "x" + std::to_string(cols) + " matrix";
    if (n.empty() || n.isNone()) return Error(key, "missing");
    if (!n.isMap() || !n["rows"].isInt() || !n["cols"].isInt() || !n["data"].isSeq())
      return Error(key, "expected " + shape);
    const int r = static_cast<int>(n["rows"]), c = static_cast<int>(n["cols"]);
    bool fits = (r == rows && (c == cols || (cols_alt > 0 && c == cols_alt)));
    if (vector) {
      const int len = r == 1 ? c : (c == 1 ? r : -1);
      fits = len == cols || (cols_alt > 0 && len == cols_alt);
    }
    if (!fits)
      return Error(key,
                   "expected " + shape + ", got " + std::to_string(r) + "x" + std::to_string(c));
    // Sizes are checked: reading allocates at most 3x3 or 1x8.
    if (n["data"].size() != static_cast<size_t>(r) * c)
      return Error(key, "expected " + std::to_string(r * c) + " numbers, got " +
                            std::to_string(n["data"].size()));
    cv::Mat m;
    try {
      n >> m;
    } catch (const cv::Exception& e) {
      return Error(key, "expected " + shape + ": " + FirstLine(e.what()));
    }
    if (m.rows != r || m.cols != c || m.channels() != 1 ||
        (m.depth() != CV_64F && m.depth() != CV_32F))
      return Error(key, "expected " + shape + " of numbers");
    m.convertTo(m, CV_64F);
    out->resize(r, c);
    for (int i = 0; i < r; ++i)
      for (int j = 0; j < c; ++j) {
        const double v = m.at<double>(i, j);
        if (!std::isfinite(v)) return Error(key, "not a finite number");
        (*out)(i, j) = v;
      }
    if (vector) {
      Eigen::MatrixXd flat = *out;
      flat.resize(r * c, 1);
      *out = flat;
    }
    return OkStatus();
  }

  Status Size(const char* key, int* out) {
    const cv::FileNode n = Node(key);
    if (n.empty() || n.isNone()) return Error(key, "missing");
    if (!n.isInt()) return Error(key, "expected an integer (px)");
    const int v = static_cast<int>(n);
    if (v < 1 || v > kMaxImageSide)
      return Error(key,
                   std::to_string(v) + " px is outside [1, " + std::to_string(kMaxImageSide) + "]");
    *out = v;
    return OkStatus();
  }

  Status Real(const char* key, double* out) {
    const cv::FileNode n = Node(key);
    if (n.empty() || n.isNone()) return Error(key, "missing");
    if (!n.isReal() && !n.isInt()) return Error(key, "expected a number");
    *out = static_cast<double>(n);
    if (!std::isfinite(*out) || *out < 0) return Error(key, "expected a finite number >= 0");
    return OkStatus();
  }

  // The key's node; an empty node when it is missing.
  cv::FileNode Node(const char* key) const {
    try {
      return fs_[key];
    } catch (const cv::Exception&) {
      return cv::FileNode();
    }
  }
  Status Error(const std::string& key, const std::string& what) const {
    return InvalidArgument(path_ + ": " + key + ": " + what);
  }

 private:
  static std::string FirstLine(const std::string& s) { return s.substr(0, s.find('\n')); }
  std::string path_;
  cv::FileStorage fs_;
};

}  // namespace

bool IsOpenCvFileStorage(const std::string& path) {
  std::ifstream in(path);
  std::string head(9, '\0');
  in.read(head.data(), 9);
  return in && (head == "%YAML:1.0" || head == "%YAML 1.0");
}

Result<OpenCvCameraFile> LoadOpenCvCamera(const std::string& path) {
  FileStorageReader r(path);
  CVBAR_RETURN_IF_ERROR(r.Open());
  OpenCvCameraFile f;
  Eigen::MatrixXd m;
  CVBAR_RETURN_IF_ERROR(r.Matrix("camera_matrix", 3, 3, &m));
  f.K = m;
  CVBAR_RETURN_IF_ERROR(r.Matrix("distortion_coefficients", 1, 5, &m, 8, true));
  f.distortion = m;
  CVBAR_RETURN_IF_ERROR(r.Size("image_width", &f.width));
  CVBAR_RETURN_IF_ERROR(r.Size("image_height", &f.height));
  CVBAR_RETURN_IF_ERROR(r.Real("rms", &f.rms));
  const cv::FileNode views = r.Node("views");
  if (!views.empty() && !views.isNone()) {
    if (!views.isSeq()) return r.Error("views", "expected a sequence of file names");
    for (const cv::FileNode& v : views)
      if (!v.isString()) return r.Error("views", "expected a sequence of file names");
    const cv::FileNode per_view = r.Node("per_view_rms");
    if (!per_view.empty() && !per_view.isNone() && views.size() > 0)
      CVBAR_RETURN_IF_ERROR(r.Matrix("per_view_rms", 1, static_cast<int>(views.size()), &m));
  }
  return f;
}

Result<OpenCvStereoFile> LoadOpenCvStereo(const std::string& path) {
  FileStorageReader r(path);
  CVBAR_RETURN_IF_ERROR(r.Open());
  OpenCvStereoFile f;
  Eigen::MatrixXd m;
  CVBAR_RETURN_IF_ERROR(r.Matrix("K1", 3, 3, &m));
  f.K1 = m;
  CVBAR_RETURN_IF_ERROR(r.Matrix("D1", 1, 5, &m, 8, true));
  f.D1 = m;
  CVBAR_RETURN_IF_ERROR(r.Matrix("K2", 3, 3, &m));
  f.K2 = m;
  CVBAR_RETURN_IF_ERROR(r.Matrix("D2", 1, 5, &m, 8, true));
  f.D2 = m;
  CVBAR_RETURN_IF_ERROR(r.Matrix("R", 3, 3, &m));
  f.R = m;
  if (!(f.R * f.R.transpose()).isApprox(Eigen::Matrix3d::Identity(), 1e-6) || f.R.determinant() < 0)
    return r.Error("R", "not a rotation matrix");
  CVBAR_RETURN_IF_ERROR(r.Matrix("T", 3, 1, &m));
  f.T = m;
  CVBAR_RETURN_IF_ERROR(r.Matrix("E", 3, 3, &m));
  f.E = m;
  CVBAR_RETURN_IF_ERROR(r.Matrix("F", 3, 3, &m));
  f.F = m;
  CVBAR_RETURN_IF_ERROR(r.Size("image_width", &f.width));
  CVBAR_RETURN_IF_ERROR(r.Size("image_height", &f.height));
  CVBAR_RETURN_IF_ERROR(r.Real("rms", &f.rms));
  return f;
}

Result<Rig> RigFromStereoFile(const OpenCvStereoFile& s, const StereoRigOptions& o) {
  for (int k = 0; k < 2; ++k) {
    const Eigen::VectorXd& d = k == 0 ? s.D1 : s.D2;
    if (d.size() != 5)
      return FailedPrecondition(std::string(k == 0 ? "D1" : "D2") + ": " +
                                std::to_string(d.size()) +
                                " distortion coefficients (rational model): a rig holds the "
                                "5-coefficient model only (calibrate with --model 5)");
  }
  // x_in_camera1 = camera1_from_world * x; x_in_camera2 = (R, T) * x_in_camera1.
  const Rigid3d camera1_from_world = o.world_from_camera1.Inverse();
  const Rigid3d camera2_from_camera1 = Rigid3d::FromMatrix(s.R, s.T);
  Rig rig;
  for (int k = 0; k < 2; ++k) {
    CameraModel cam;
    cam.name = o.names[k];
    cam.width = s.width;
    cam.height = s.height;
    cam.K = k == 0 ? s.K1 : s.K2;
    cam.distortion = k == 0 ? s.D1 : s.D2;
    cam.camera_from_world = k == 0 ? camera1_from_world : camera2_from_camera1 * camera1_from_world;
    rig.cameras.push_back(cam);
  }
  return rig;
}

}  // namespace cvbar
