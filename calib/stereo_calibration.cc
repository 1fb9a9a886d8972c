#include "calib/stereo_calibration.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <string>

#include "calib/calibration_files.h"
#include "server/base/file_util.h"

namespace cvbar {
namespace {

std::string PairName(const StereoObservation& p) { return p.left.name + " + " + p.right.name; }

struct StereoFit {
  cv::Mat K1, D1, K2, D2, R, T, E, F;
  double rms = 0, rms_fixed = 0, rms_joint = -1;
  bool refined = false;
  std::vector<double> per_pair;
};

StereoFit FitPairs(const std::vector<const StereoObservation*>& pairs, cv::Size size,
                   const CameraCalibration& left, const CameraCalibration& right,
                   const StereoCalibrationOptions& o) {
  // A pair uses the corners both views hold (all of a chessboard).
  std::vector<std::vector<cv::Point3f>> objects;
  std::vector<std::vector<cv::Point2f>> l, r;
  for (const StereoObservation* p : pairs) {
    BoardObservation common;
    l.emplace_back();
    r.emplace_back();
    CommonCorners(p->left, p->right, &common.ids, &l.back(), &r.back());
    if (p->left.ids.empty()) common.ids.clear();  // chessboard: the whole board, in order
    objects.push_back(ObjectPointsOf(o.board, common));
  }
  const cv::TermCriteria stop(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12);
  const int model = o.model == DistortionModel::kRational8 ? cv::CALIB_RATIONAL_MODEL : 0;
  StereoFit f;
  f.K1 = left.camera_matrix.clone();
  f.D1 = left.distortion_coefficients.clone();
  f.K2 = right.camera_matrix.clone();
  f.D2 = right.distortion_coefficients.clone();
  cv::Mat errors;
  f.rms_fixed = cv::stereoCalibrate(objects, l, r, f.K1, f.D1, f.K2, f.D2, size, f.R, f.T, f.E, f.F,
                                    errors, cv::CALIB_FIX_INTRINSIC | model, stop);
  f.rms = f.rms_fixed;
  if (o.refine) {
    StereoFit j;
    j.K1 = f.K1.clone();
    j.D1 = f.D1.clone();
    j.K2 = f.K2.clone();
    j.D2 = f.D2.clone();
    j.R = f.R.clone();
    j.T = f.T.clone();
    cv::Mat joint_errors;
    f.rms_joint = cv::stereoCalibrate(
        objects, l, r, j.K1, j.D1, j.K2, j.D2, size, j.R, j.T, j.E, j.F, joint_errors,
        cv::CALIB_USE_INTRINSIC_GUESS | cv::CALIB_USE_EXTRINSIC_GUESS | model, stop);
    if (f.rms_joint < f.rms_fixed) {
      f.K1 = j.K1, f.D1 = j.D1, f.K2 = j.K2, f.D2 = j.D2;
      f.R = j.R, f.T = j.T, f.E = j.E, f.F = j.F;
      f.rms = f.rms_joint;
      f.refined = true;
      errors = joint_errors;
    }
  }
  errors.convertTo(errors, CV_64F);
  for (int v = 0; v < errors.rows; ++v) {
    const double a = errors.at<double>(v, 0), b = errors.at<double>(v, 1);
    f.per_pair.push_back(std::sqrt(0.5 * (a * a + b * b)));
  }
  // Keep 1 x n distortion, as the camera command writes it.
  f.D1 = f.D1.reshape(1, 1).clone();
  f.D2 = f.D2.reshape(1, 1).clone();
  f.T = f.T.reshape(1, 3).clone();
  return f;
}

Status CheckWritten(const std::string& path) { return LoadStereoCalibration(path).status(); }

}  // namespace

Status StereoCalibrationOptions::Check() const {
  CameraCalibrationOptions camera;
  camera.board = board;
  camera.max_view_error_px = max_view_error_px;
  camera.min_views = min_views;
  CVBAR_RETURN_IF_ERROR(camera.Check());
  if (!rig_out.empty() && model != DistortionModel::kFive)
    return InvalidArgument("--rig-out: a rig file holds the 5-coefficient model only (--model 5)");
  return OkStatus();
}

Result<StereoCalibration> CalibrateStereoPairs(const std::vector<StereoObservation>& pairs,
                                               cv::Size image_size,
                                               const StereoCalibrationOptions& o) {
  CVBAR_RETURN_IF_ERROR(o.Check());
  StereoCalibration c;
  std::vector<const StereoObservation*> both;
  for (const StereoObservation& p : pairs) {
    const bool l = ViewUsable(o.board, p.left), r = ViewUsable(o.board, p.right);
    std::vector<int> ids;
    std::vector<cv::Point2f> a, b;
    if (l && r) CommonCorners(p.left, p.right, &ids, &a, &b);
    const bool shared = l && r && static_cast<int>(ids.size()) >= o.board.min_corners;
    if (shared) {
      both.push_back(&p);
    } else {
      c.rejected.push_back({PairName(p), l && r
                                             ? std::to_string(ids.size()) +
                                                   " corners seen in both images, need " +
                                                   std::to_string(o.board.min_corners)
                                             : std::string("no ") + o.board.Text() + " board in " +
                                                   (l   ? "the right image"
                                                    : r ? "the left image"
                                                        : "either image")});
    }
  }
  if (both.size() < static_cast<size_t>(o.min_views))
    return FailedPrecondition("too few pairs: " + std::to_string(both.size()) + " of " +
                              std::to_string(pairs.size()) + " with a " + o.board.Text() +
                              " board in both, need " + std::to_string(o.min_views));
  // Intrinsics, each camera from its own views of the usable pairs.
  CameraCalibrationOptions co;
  co.board = o.board;
  co.model = o.model;
  co.max_view_error_px = o.max_view_error_px;
  co.min_views = o.min_views;
  std::vector<BoardObservation> lv, rv;
  for (const StereoObservation* p : both) {
    lv.push_back(p->left);
    rv.push_back(p->right);
  }
  Result<CameraCalibration> left = CalibrateCameraViews(lv, image_size, co);
  if (!left.ok()) return Status(left.status().code(), "left: " + left.status().message());
  Result<CameraCalibration> right = CalibrateCameraViews(rv, image_size, co);
  if (!right.ok()) return Status(right.status().code(), "right: " + right.status().message());
  const std::set<std::string> left_kept(left->views.begin(), left->views.end());
  const std::set<std::string> right_kept(right->views.begin(), right->views.end());
  std::vector<const StereoObservation*> kept;
  for (const StereoObservation* p : both) {
    if (!left_kept.count(p->left.name)) {
      c.rejected.push_back({PairName(*p), "left view rejected by the camera calibration"});
    } else if (!right_kept.count(p->right.name)) {
      c.rejected.push_back({PairName(*p), "right view rejected by the camera calibration"});
    } else {
      kept.push_back(p);
    }
  }
  if (kept.size() < static_cast<size_t>(o.min_views))
    return FailedPrecondition("too few pairs: " + std::to_string(kept.size()) +
                              " kept by both camera calibrations, need " +
                              std::to_string(o.min_views));
  StereoFit fit;
  try {
    for (int round = 0;; ++round) {
      fit = FitPairs(kept, image_size, *left, *right, o);
      double limit;
      const std::vector<size_t> outliers =
          OutlierViews(fit.per_pair, o.max_view_error_px, o.min_views, &limit);
      if (outliers.empty() || round == kMaxRejectionRounds) break;
      for (size_t v : outliers) {
        char reason[96];
        std::snprintf(reason, sizeof reason, "pair RMS %.2f px > %.2f px", fit.per_pair[v], limit);
        c.rejected.push_back({PairName(*kept[v]), reason});
      }
      kept = WithoutIndices(kept, outliers);
    }
  } catch (const cv::Exception& e) {
    return Internal(std::string("stereoCalibrate failed: ") + e.what());
  }
  c.image_size = image_size;
  c.K1 = fit.K1, c.D1 = fit.D1, c.K2 = fit.K2, c.D2 = fit.D2;
  c.R = fit.R, c.T = fit.T, c.E = fit.E, c.F = fit.F;
  c.rms = fit.rms;
  c.rms_fixed = fit.rms_fixed;
  c.rms_joint = fit.rms_joint;
  c.refined = fit.refined;
  c.per_pair_rms = fit.per_pair;
  for (const StereoObservation* p : kept) {
    c.left_views.push_back(p->left.name);
    c.right_views.push_back(p->right.name);
    c.left_corners.push_back(p->left.corners);
    c.right_corners.push_back(p->right.corners);
  }
  return c;
}

Status WriteStereoReport(const StereoCalibration& c, const std::string& path) {
  cv::Mat panels[2];
  for (int k = 0; k < 2; ++k) {
    CameraCalibration side;
    side.image_size = c.image_size;
    side.views = k == 0 ? c.left_views : c.right_views;
    side.corners = k == 0 ? c.left_corners : c.right_corners;
    side.per_view_rms = c.per_pair_rms;
    side.rms = c.rms;
    side.rejected = c.rejected;
    panels[k] = DrawCalibrationReport(side);
    cv::putText(panels[k], k == 0 ? "camera 1 (left)" : "camera 2 (right)", cv::Point(10, 20),
                cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
  }
  cv::Mat both;
  cv::hconcat(panels[0], panels[1], both);
  cv::Mat report(both.rows + 30, both.cols, CV_8UC3, cv::Scalar(24, 24, 24));
  both.copyTo(report(cv::Rect(0, 0, both.cols, both.rows)));
  char joint[32] = "not run";
  if (c.rms_joint >= 0) std::snprintf(joint, sizeof joint, "%.4f px", c.rms_joint);
  char text[200];
  std::snprintf(text, sizeof text,
                "%zu pairs: baseline %.5f m, RMS %.4f px (intrinsics fixed %.4f px, joint %s), "
                "%zu rejected",
                c.left_views.size(), cv::norm(c.T), c.rms, c.rms_fixed, joint, c.rejected.size());
  cv::putText(report, text, cv::Point(10, both.rows + 20), cv::FONT_HERSHEY_SIMPLEX, 0.45,
              cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
  return WritePngAtomic(report, path);
}

namespace {

Status ImagePairs(const StereoCalibrationOptions& o, std::vector<StereoObservation>* pairs,
                  cv::Size* size) {
  Result<std::vector<std::string>> left_files = GlobImages("left", o.left);
  if (!left_files.ok()) return left_files.status();
  Result<std::vector<std::string>> right_files = GlobImages("right", o.right);
  if (!right_files.ok()) return right_files.status();
  if (left_files->size() != right_files->size())
    return InvalidArgument("--left matches " + std::to_string(left_files->size()) +
                           " files but --right matches " + std::to_string(right_files->size()) +
                           ": pairs are matched in sorted order");
  cv::Size left_size, right_size;
  Result<std::vector<BoardObservation>> left = DetectBoardImages(*left_files, o.board, &left_size);
  if (!left.ok()) return left.status();
  Result<std::vector<BoardObservation>> right =
      DetectBoardImages(*right_files, o.board, &right_size);
  if (!right.ok()) return right.status();
  if (left_size != right_size)
    return InvalidArgument((*right_files)[0] + ": " + std::to_string(right_size.width) + "x" +
                           std::to_string(right_size.height) + ", but " + (*left_files)[0] +
                           " is " + std::to_string(left_size.width) + "x" +
                           std::to_string(left_size.height));
  for (size_t k = 0; k < left->size(); ++k) pairs->push_back({(*left)[k], (*right)[k]});
  *size = left_size;
  return OkStatus();
}

// The pairs of two cameras of a recording (--cameras A,B; default: its only
// two), every set where either sees the board.
Status RecordingPairs(const StereoCalibrationOptions& o, std::vector<StereoObservation>* pairs,
                      cv::Size* size) {
  std::vector<std::string> names;
  if (!o.cameras.empty()) {
    Result<std::vector<std::string>> split = SplitNames("cameras", o.cameras);
    if (!split.ok()) return split.status();
    names = *split;
    if (names.size() != 2)
      return InvalidArgument("--cameras '" + o.cameras + "': name two cameras, A,B");
  } else {
    Result<std::vector<std::string>> all = RecordingCameraNames(o.recording);
    if (!all.ok()) return all.status();
    if (all->size() != 2) {
      std::string list;
      for (const std::string& n : *all) list += (list.empty() ? "" : ", ") + n;
      return InvalidArgument("--recording " + o.recording + ": " + std::to_string(all->size()) +
                             " cameras (" + list + "): pick two with --cameras A,B");
    }
  }
  Result<BoardViewSets> sets = LoadRecordingViewSets(o.recording, names, o.board);
  if (!sets.ok()) return sets.status();
  if (sets->sizes[0] != sets->sizes[1])
    return InvalidArgument("--recording " + o.recording + ": " + sets->cameras[0] + " and " +
                           sets->cameras[1] + " differ in image size");
  for (std::vector<BoardObservation>& s : sets->sets) pairs->push_back({s[0], s[1]});
  *size = sets->sizes[0];
  return OkStatus();
}

}  // namespace

Result<StereoCalibration> RunStereoCalibration(const StereoCalibrationOptions& o) {
  CVBAR_RETURN_IF_ERROR(o.Check());
  CVBAR_RETURN_IF_ERROR(o.CheckInput());
  std::vector<StereoObservation> pairs;
  cv::Size size;
  if (!o.recording.empty()) {
    CVBAR_RETURN_IF_ERROR(RecordingPairs(o, &pairs, &size));
  } else {
    CVBAR_RETURN_IF_ERROR(ImagePairs(o, &pairs, &size));
  }
  Result<StereoCalibration> c = CalibrateStereoPairs(pairs, size, o);
  if (!c.ok()) return c.status();
  Result<Rig> rig = Rig{};
  if (!o.rig_out.empty()) {
    rig = StereoRig(*c);
    if (!rig.ok()) return rig.status();
  }
  // The report and the rig first: if one cannot be written, no stereo file
  // is left behind either (each file is atomic on its own, the set is not).
  if (!o.report.empty()) CVBAR_RETURN_IF_ERROR(WriteStereoReport(*c, o.report));
  if (!o.rig_out.empty()) CVBAR_RETURN_IF_ERROR(SaveRig(*rig, o.rig_out));
  CVBAR_RETURN_IF_ERROR(WriteStereoCalibration(*c, o.out));
  return c;
}

Status StereoCalibrationOptions::CheckInput() const {
  const bool images = !left.empty() || !right.empty();
  if (images == !recording.empty())
    return InvalidArgument("give either --left and --right, or --recording");
  if (images && (left.empty() || right.empty()))
    return InvalidArgument(left.empty() ? "--left: required by 'stereo'"
                                        : "--right: required by 'stereo'");
  if (!cameras.empty() && recording.empty())
    return InvalidArgument("--cameras: only with --recording");
  return OkStatus();
}

Status WriteStereoCalibration(const StereoCalibration& c, const std::string& path) {
  std::string yaml;
  try {
    cv::FileStorage fs(".yml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
    fs << "K1" << c.K1 << "D1" << c.D1 << "K2" << c.K2 << "D2" << c.D2;
    fs << "R" << c.R << "T" << c.T << "E" << c.E << "F" << c.F;
    fs << "image_width" << c.image_size.width << "image_height" << c.image_size.height;
    fs << "rms" << c.rms;
    yaml = fs.releaseAndGetString();
  } catch (const cv::Exception& e) {
    return Internal(path + ": cannot format the YAML: " + e.what());
  }
  return WriteFileAtomic(path, yaml, CheckWritten);
}

Result<Rig> StereoRig(const StereoCalibration& c) {
  if (c.D1.total() != 5 || c.D2.total() != 5)
    return FailedPrecondition("rig file: holds the 5-coefficient distortion model only");
  // One conversion, shared with cvbar-trackd's reading of stereo.yml.
  OpenCvStereoFile f;
  f.width = c.image_size.width;
  f.height = c.image_size.height;
  const auto matrix = [](const cv::Mat& m) {
    Eigen::MatrixXd out(m.rows, m.cols);
    for (int i = 0; i < m.rows; ++i)
      for (int j = 0; j < m.cols; ++j) out(i, j) = m.at<double>(i, j);
    return out;
  };
  f.K1 = matrix(c.K1);
  f.K2 = matrix(c.K2);
  f.D1 = matrix(c.D1.reshape(1, 5));
  f.D2 = matrix(c.D2.reshape(1, 5));
  f.R = matrix(c.R);
  f.T = matrix(c.T.reshape(1, 3));
  return RigFromStereoFile(f);
}

}  // namespace cvbar
