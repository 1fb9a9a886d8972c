#include "calib/extrinsics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/calibration_files.h"

namespace cvbar {
namespace {

// Exp of a small twist (rotation vector w, translation v), applied on the left.
Rigid3d Perturbed(const Rigid3d& T, const Eigen::Matrix<double, 6, 1>& d) {
  const Eigen::Vector3d w = d.head<3>();
  const double a = w.norm();
  const Eigen::Quaterniond q =
      a > 0 ? Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a)) : Eigen::Quaterniond::Identity();
  return Rigid3d(q, d.tail<3>()) * T;
}

// Distorted reprojection residuals (px, x then y per corner) of one view
// seen by `camera` at camera_from_board.
void Residuals(const CameraModel& camera, const Rigid3d& camera_from_board,
               const std::vector<Eigen::Vector3d>& object, const std::vector<cv::Point2f>& corners,
               Eigen::VectorXd* out, int offset) {
  CameraModel c = camera;
  c.camera_from_world = camera_from_board;
  for (size_t j = 0; j < object.size(); ++j) {
    Eigen::Vector2d px(1e6, 1e6);  // behind the camera: a huge residual
    c.Project(object[j], &px);
    (*out)(offset + 2 * j) = px.x() - corners[j].x;
    (*out)(offset + 2 * j + 1) = px.y() - corners[j].y;
  }
}

double Rms(const Eigen::VectorXd& r) { return std::sqrt(r.squaredNorm() / (r.size() / 2)); }

double AngleDeg(const Rigid3d& a, const Rigid3d& b) {
  return a.rotation.angularDistance(b.rotation) * 180.0 / M_PI;
}

cv::Mat CvK(const CameraModel& c) {
  cv::Mat K(3, 3, CV_64F);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) K.at<double>(i, j) = c.K(i, j);
  return K;
}

cv::Mat CvD(const CameraModel& c) {
  cv::Mat D(1, 5, CV_64F);
  for (int i = 0; i < 5; ++i) D.at<double>(0, i) = c.distortion(i);
  return D;
}

// camera_from_board by solvePnP (iterative) then Levenberg-Marquardt.
Result<Rigid3d> SolveView(const CameraModel& camera, const BoardSpec& board,
                          const std::vector<cv::Point2f>& corners, const std::string& image) {
  const std::vector<cv::Point3f> object = BoardObjectPoints(board);
  const cv::Mat K = CvK(camera), D = CvD(camera);
  cv::Mat rvec, tvec;
  try {
    if (!cv::solvePnP(object, corners, K, D, rvec, tvec, false, cv::SOLVEPNP_ITERATIVE))
      return FailedPrecondition(image + ": no board pose fits its corners");
    cv::solvePnPRefineLM(
        object, corners, K, D, rvec, tvec,
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-12));
  } catch (const cv::Exception& e) {
    return FailedPrecondition(image + ": no board pose fits its corners: " + e.err);
  }
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = R.at<double>(i, j);
  return Rigid3d::FromMatrix(
      r, Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
}

// Grey mean of a 5x5 patch around p (clamped to the image).
Status ParseImages(const ExtrinsicsOptions& o, const Rig& rig, const std::string& source,
                   std::vector<std::string>* files) {
  files->assign(rig.cameras.size(), "");
  std::string names;
  for (const CameraModel& c : rig.cameras) names += (names.empty() ? "" : ", ") + c.name;
  for (size_t k = 0; k < o.images.size(); ++k) {
    const std::string& e = o.images[k];
    const size_t eq = e.find('=');
    size_t camera = k;
    std::string file = e;
    if (eq != std::string::npos) {
      const std::string name = e.substr(0, eq);
      file = e.substr(eq + 1);
      camera = rig.cameras.size();
      for (size_t c = 0; c < rig.cameras.size(); ++c)
        if (rig.cameras[c].name == name) camera = c;
      if (camera == rig.cameras.size())
        return InvalidArgument("--images: " + file + ": no camera named '" + name + "' in " +
                               source + " (cameras: " + names + ")");
    } else if (camera >= rig.cameras.size()) {
      return InvalidArgument("--images: " + file + ": " + std::to_string(o.images.size()) +
                             " images for the " + std::to_string(rig.cameras.size()) +
                             " cameras of " + source);
    }
    if (file.empty()) return InvalidArgument("--images: '" + e + "': no file name");
    if (!(*files)[camera].empty())
      return InvalidArgument("--images: two images for camera '" + rig.cameras[camera].name + "'");
    (*files)[camera] = file;
  }
  return OkStatus();
}

}  // namespace

Rigid3d CanvasFromBoard(const BoardPlacement& p, const BoardSpec& board) {
  // Columns of R: the board's x, y, z axes in the canvas frame.
  Eigen::Matrix3d R0;
  if (p.faces_canvas) {
    R0 << -1, 0, 0, 0, -1, 0, 0, 0, 1;  // x -> -x, y -> -y, z (into the board) -> +z
  } else {
    R0 << 1, 0, 0, 0, -1, 0, 0, 0, -1;  // x -> +x, y -> -y, z -> -z
  }
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(p.rotation_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ())
          .toRotationMatrix() *
      R0;
  const Eigen::Vector3d centre_in_board((board.cols - 1) * board.square_m / 2,
                                        (board.rows - 1) * board.square_m / 2, 0);
  return Rigid3d::FromMatrix(R, p.centre_in_canvas - R * centre_in_board);
}

Status ExtrinsicsOptions::Check() const {
  if (rig.empty() == stereo.empty()) return InvalidArgument("--rig or --stereo: give exactly one");
  if (images.empty()) return InvalidArgument("--images: required");
  if (board_on_canvas.has_value() == board_at.has_value())
    return InvalidArgument("--board-on-canvas or --board-at: give exactly one");
  if (!std::isfinite(board_rotation_deg) || std::abs(board_rotation_deg) > 360)
    return InvalidArgument("--board-rotation: must be in [-360, 360] degrees");
  if (out.empty()) return InvalidArgument("--out: required");
  return board.Check();
}

BoardPlacement ExtrinsicsOptions::Placement() const {
  BoardPlacement p;
  if (board_on_canvas) {
    p.centre_in_canvas = Eigen::Vector3d(board_on_canvas->x(), board_on_canvas->y(), 0);
  } else if (board_at) {
    p.centre_in_canvas = *board_at;
    p.faces_canvas = true;
  }
  p.rotation_deg = board_rotation_deg;
  return p;
}

Result<ExtrinsicsResult> EstimateExtrinsics(const Rig& rig,
                                            const std::vector<ExtrinsicsView>& views,
                                            const BoardSpec& board, const BoardPlacement& placement,
                                            bool independent) {
  if (views.empty()) return InvalidArgument("extrinsics: no camera has a board view");
  const size_t n = static_cast<size_t>(board.cols) * board.rows;
  for (const ExtrinsicsView& v : views)
    if (v.camera < 0 || static_cast<size_t>(v.camera) >= rig.cameras.size() ||
        v.corners.size() != n)
      return InvalidArgument(v.image + ": not a view of a rig camera with " + std::to_string(n) +
                             " corners");
  std::vector<bool> seen(rig.cameras.size(), false);
  for (const ExtrinsicsView& v : views) {
    if (seen[v.camera])
      return InvalidArgument(v.image + ": a second view of camera '" + rig.cameras[v.camera].name +
                             "'");
    seen[v.camera] = true;
  }
  const Rigid3d canvas_from_board = CanvasFromBoard(placement, board);
  const Rigid3d board_from_canvas = canvas_from_board.Inverse();
  std::vector<Eigen::Vector3d> object;
  for (const cv::Point3f& p : BoardObjectPoints(board)) object.emplace_back(p.x, p.y, p.z);

  ExtrinsicsResult r;
  r.cameras.resize(rig.cameras.size());
  r.independent = rig;
  // Independent: each view's own PnP.
  std::vector<Rigid3d> camera_from_canvas(rig.cameras.size());
  for (const ExtrinsicsView& v : views) {
    Result<Rigid3d> solved = SolveView(rig.cameras[v.camera], board, v.corners, v.image);
    if (!solved.ok()) return solved.status();
    const Rigid3d camera_from_board = *solved;
    camera_from_canvas[v.camera] = camera_from_board * board_from_canvas;
    r.independent.cameras[v.camera].camera_from_world = camera_from_canvas[v.camera];
    Eigen::VectorXd res(2 * n);
    Residuals(rig.cameras[v.camera], camera_from_board, object, v.corners, &res, 0);
    r.cameras[v.camera].independent_rms_px = Rms(res);
  }
  if (independent)
    for (size_t k = 0; k < rig.cameras.size(); ++k)
      if (!seen[k])
        return InvalidArgument("extrinsics: camera '" + rig.cameras[k].name +
                               "' has no image (the independent mode needs one per camera)");

  // Joint: x_in_camera_k = camera_k_from_rig * rig_from_canvas * x_in_canvas,
  // camera_k_from_rig being the calibration's camera_from_world. Start from
  // the first view's PnP, then Levenberg-Marquardt on rig_from_canvas.
  const int first = views[0].camera;
  Rigid3d rig_from_canvas =
      rig.cameras[first].camera_from_world.Inverse() * camera_from_canvas[first];
  const auto residuals = [&](const Rigid3d& T, Eigen::VectorXd* res) {
    res->resize(2 * n * views.size());
    for (size_t k = 0; k < views.size(); ++k) {
      const CameraModel& c = rig.cameras[views[k].camera];
      Residuals(c, c.camera_from_world * T * canvas_from_board, object, views[k].corners, res,
                static_cast<int>(2 * n * k));
    }
  };
  Eigen::VectorXd res;
  residuals(rig_from_canvas, &res);
  double cost = res.squaredNorm(), lambda = 1e-3;
  for (int it = 0; it < 100; ++it) {
    Eigen::MatrixXd J(res.size(), 6);
    for (int p = 0; p < 6; ++p) {
      Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
      const double h = 1e-7;
      d(p) = h;
      Eigen::VectorXd plus, minus;
      residuals(Perturbed(rig_from_canvas, d), &plus);
      residuals(Perturbed(rig_from_canvas, -d), &minus);
      J.col(p) = (plus - minus) / (2 * h);
    }
    const Eigen::Matrix<double, 6, 6> JtJ = J.transpose() * J;
    const Eigen::Matrix<double, 6, 1> g = J.transpose() * res;
    bool improved = false;
    while (lambda < 1e8) {
      Eigen::Matrix<double, 6, 6> A = JtJ;
      A.diagonal() *= 1 + lambda;
      const Eigen::Matrix<double, 6, 1> step = -A.ldlt().solve(g);
      const Rigid3d trial = Perturbed(rig_from_canvas, step);
      Eigen::VectorXd trial_res;
      residuals(trial, &trial_res);
      if (trial_res.squaredNorm() < cost) {
        const double gain = cost - trial_res.squaredNorm();
        rig_from_canvas = trial;
        res = trial_res;
        cost = res.squaredNorm();
        lambda = std::max(lambda / 10, 1e-9);
        improved = gain > 1e-14 * std::max(cost, 1.0);
        break;
      }
      lambda *= 10;
    }
    if (!improved) break;
  }
  r.joint = rig;
  for (CameraModel& c : r.joint.cameras)
    c.camera_from_world = c.camera_from_world * rig_from_canvas;

  r.rig = independent ? r.independent : r.joint;
  double sum = 0;
  for (size_t k = 0; k < rig.cameras.size(); ++k) {
    ExtrinsicsCamera& e = r.cameras[k];
    e.name = rig.cameras[k].name;
    e.centre_in_canvas = r.rig.cameras[k].CentreInWorld();
  }
  for (size_t k = 0; k < views.size(); ++k) {
    ExtrinsicsCamera& e = r.cameras[views[k].camera];
    const CameraModel& jc = r.joint.cameras[views[k].camera];
    const CameraModel& ic = r.independent.cameras[views[k].camera];
    e.image = views[k].image;
    Eigen::VectorXd one(2 * n);
    Residuals(jc, jc.camera_from_world * canvas_from_board, object, views[k].corners, &one, 0);
    e.rms_px = independent ? e.independent_rms_px : Rms(one);
    sum += e.rms_px * e.rms_px;
    e.disagreement_m = (jc.CentreInWorld() - ic.CentreInWorld()).norm();
    e.disagreement_deg = AngleDeg(jc.camera_from_world, ic.camera_from_world);
  }
  r.rms_px = std::sqrt(sum / views.size());
  return r;
}

Result<ExtrinsicsResult> RunExtrinsics(const ExtrinsicsOptions& o) {
  CVBAR_RETURN_IF_ERROR(o.Check());
  const std::string source = o.rig.empty() ? o.stereo : o.rig;
  Rig rig;
  if (!o.rig.empty()) {
    CVBAR_ASSIGN_OR_RETURN(rig, LoadRig(o.rig));
  } else {
    Result<OpenCvStereoFile> f = LoadOpenCvStereo(o.stereo);
    if (!f.ok()) return f.status();
    Result<Rig> r = RigFromStereoFile(*f);
    if (!r.ok()) return Status(r.status().code(), o.stereo + ": " + r.status().message());
    rig = *r;
  }
  std::vector<std::string> files;
  CVBAR_RETURN_IF_ERROR(ParseImages(o, rig, source, &files));
  std::vector<ExtrinsicsView> views;
  for (size_t k = 0; k < files.size(); ++k) {
    if (files[k].empty()) continue;
    const CameraModel& c = rig.cameras[k];
    cv::Mat grey;
    try {
      grey = cv::imread(files[k], cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception&) {
    }
    if (grey.empty()) return NotFound(files[k] + ": cannot read the image");
    CVBAR_RETURN_IF_ERROR(CheckImageSize(source + " (camera '" + c.name + "')",
                                         cv::Size(c.width, c.height), files[k], grey.size()));
    Result<std::vector<cv::Point2f>> corners = DetectBoard(grey, o.board, files[k]);
    if (!corners.ok())
      return Status(corners.status().code(),
                    corners.status().message() + " (camera '" + c.name + "')");
    views.push_back({static_cast<int>(k), files[k], *corners});
  }
  Result<ExtrinsicsResult> r =
      EstimateExtrinsics(rig, views, o.board, o.Placement(), o.independent);
  if (!r.ok()) return r.status();
  CVBAR_RETURN_IF_ERROR(SaveRig(r->rig, o.out));
  return r;
}

}  // namespace cvbar
