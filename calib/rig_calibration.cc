// Rig calibration from board views: loading each camera's views, the start
// from per-camera OpenCV calibrations and board poses, the joint bundle
// adjustment, the comparison with cv::stereoCalibrate and the report. Longer
// than 400 lines because these steps are one pipeline over the same view
// sets; the solver itself is calib/bundle_adjustment.cc.
#include "calib/rig_calibration.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "server/base/file_util.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

bool IsImage(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e == ".png" || e == ".jpg" || e == ".jpeg" || e == ".bmp" || e == ".tif" || e == ".tiff" ||
         e == ".pgm" || e == ".ppm";
}

Rigid3d FromRvecTvec(const cv::Mat& rvec, const cv::Mat& tvec) {
  Pose6 p;
  for (int i = 0; i < 3; ++i) {
    p(i) = rvec.at<double>(i);
    p(3 + i) = tvec.at<double>(i);
  }
  return FromPose6(p);
}

// The candidate closest to all others (rotation angle in radians plus
// translation in metres): a median of poses that ignores a bad view.
Rigid3d MedoidPose(const std::vector<Rigid3d>& poses) {
  size_t best = 0;
  double best_cost = 1e300;
  for (size_t a = 0; a < poses.size(); ++a) {
    double cost = 0;
    for (size_t b = 0; b < poses.size(); ++b)
      cost += poses[a].rotation.angularDistance(poses[b].rotation) +
              (poses[a].translation - poses[b].translation).norm();
    if (cost < best_cost) {
      best_cost = cost;
      best = a;
    }
  }
  return poses[best];
}

std::vector<int> AllIds(size_t n) {
  std::vector<int> ids(n);
  for (size_t i = 0; i < n; ++i) ids[i] = static_cast<int>(i);
  return ids;
}

BaBoard BaBoardOf(const BoardSpec& b) {
  BaBoard out;
  for (const cv::Point3f& p : BoardObjectPoints(b)) out.corners.emplace_back(p.x, p.y, p.z);
  return out;
}

// cv::stereoCalibrate from the Zhang intrinsics on the sets both cameras
// kept, then its RMS on the bundle adjustment's inlier corners of those sets
// (board poses refit with its cameras fixed), and the bundle adjustment's on
// the same corners.
void CompareWithOpenCv(const BoardSpec& board, const std::vector<BaCamera>& start,
                       const RigCalibration& c, double* opencv_rms, double* ba_rms) {
  const BaResult& ba = c.ba;
  const std::vector<BaObservation>& obs = c.observations;
  std::map<int, std::array<int, 2>> by_view;  // view -> observation of camera 0 and 1
  const std::vector<int> whole = AllIds(board.CornerCount());  // a full view's ids
  for (size_t k = 0; k < obs.size(); ++k) {
    if (!ba.observation_kept[k] || obs[k].ids != whole) continue;
    auto [it, fresh] = by_view.try_emplace(obs[k].view, std::array<int, 2>{-1, -1});
    it->second[obs[k].camera] = static_cast<int>(k);
  }
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image[2];
  std::vector<BaObservation> same;
  std::vector<std::vector<bool>> use;
  std::vector<int> same_index;
  for (const auto& [view, pair] : by_view) {
    if (pair[0] < 0 || pair[1] < 0) continue;
    object.push_back(BoardObjectPoints(board));
    for (int side = 0; side < 2; ++side) {
      std::vector<cv::Point2f> pts;
      for (const Eigen::Vector2d& p : obs[pair[side]].pixels)
        pts.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
      image[side].push_back(pts);
      same.push_back(obs[pair[side]]);
      use.push_back(ba.inlier[pair[side]]);
      same_index.push_back(pair[side]);
    }
  }
  if (object.size() < 3) return;
  cv::Mat K[2], D[2];
  for (int side = 0; side < 2; ++side) {
    cv::eigen2cv(Eigen::Matrix3d(CameraMatrixOf(start[side].intrinsics)), K[side]);
    const Vector5d d = DistortionOf(start[side].intrinsics);
    D[side] = (cv::Mat_<double>(1, 5) << d(0), d(1), d(2), d(3), d(4));
  }
  cv::Mat R, T, E, F;
  cv::stereoCalibrate(object, image[0], image[1], K[0], D[0], K[1], D[1], start[0].image_size, R, T,
                      E, F, cv::CALIB_USE_INTRINSIC_GUESS,
                      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-9));
  std::vector<BaCamera> cv_cameras = start;
  for (int side = 0; side < 2; ++side) {
    Eigen::Matrix3d k;
    cv::cv2eigen(K[side], k);
    Vector5d d;
    for (int i = 0; i < 5; ++i) d(i) = D[side].at<double>(i);
    cv_cameras[side].intrinsics = ToIntrinsics9(k, d);
  }
  Eigen::Matrix3d r;
  Eigen::Vector3d t;
  cv::cv2eigen(R, r);
  cv::cv2eigen(T, t);
  cv_cameras[0].camera_from_rig = Rigid3d();
  cv_cameras[1].camera_from_rig = Rigid3d::FromMatrix(r, t);
  *opencv_rms = RmsWithCamerasFixed(BaBoardOf(board), cv_cameras, ba.rig_from_board, same, use);
  double sse = 0;
  int n = 0;
  for (size_t s = 0; s < same_index.size(); ++s) {
    const int k = same_index[s];
    for (size_t i = 0; i < ba.residual[k].size(); ++i)
      if (ba.inlier[k][i]) {
        sse += ba.residual[k][i].squaredNorm();
        ++n;
      }
  }
  *ba_rms = n > 0 ? std::sqrt(sse / (2.0 * n)) : -1;
}

}  // namespace

Status RigCalibrationOptions::Check() const {
  if (images.empty() == recording.empty())
    return InvalidArgument(
        "--images or --recording: exactly one (a folder of per-camera subfolders, or a "
        "cvbar-trackd --record file)");
  if (out.empty()) return InvalidArgument("--out: required");
  CVBAR_RETURN_IF_ERROR(board.Check());
  if (min_views < 3) return InvalidArgument("--min-views: must be >= 3");
  return ba.Check();
}

Result<RigViews> LoadRigViews(const std::string& folder, const BoardSpec& board) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) return NotFound("--images " + folder + ": not a folder");
  std::vector<fs::path> dirs;
  for (const fs::directory_entry& e : fs::directory_iterator(folder, ec))
    if (e.is_directory()) dirs.push_back(e.path());
  if (ec) return Unavailable("--images " + folder + ": " + ec.message());
  std::sort(dirs.begin(), dirs.end());
  if (dirs.size() < 2)
    return NotFound("--images " + folder + ": " + std::to_string(dirs.size()) +
                    " camera subfolders, need 2 or more (one per camera)");
  RigViews v;
  std::vector<std::map<std::string, BoardObservation>> per_camera;
  std::set<std::string> names;
  for (const fs::path& d : dirs) {
    std::vector<std::string> files;
    for (const fs::directory_entry& e : fs::directory_iterator(d, ec))
      if (e.is_regular_file() && IsImage(e.path())) files.push_back(e.path().string());
    std::sort(files.begin(), files.end());
    if (files.empty()) return NotFound(d.string() + ": no images");
    cv::Size size;
    Result<std::vector<BoardObservation>> seen = DetectBoardImages(files, board, &size);
    if (!seen.ok()) return seen.status();
    std::map<std::string, BoardObservation> by_name;
    for (BoardObservation& o : *seen) {
      const std::string key = fs::path(o.name).filename().string();
      names.insert(key);
      by_name[key] = std::move(o);
    }
    CVBAR_LOG(kInfo, "calib", "%s: %zu images, board in %zu", d.filename().c_str(), files.size(),
              std::count_if(by_name.begin(), by_name.end(),
                            [](const auto& kv) { return !kv.second.corners.empty(); }));
    v.cameras.push_back(d.filename().string());
    v.sizes.push_back(size);
    per_camera.push_back(std::move(by_name));
  }
  for (const std::string& name : names) {
    std::vector<BoardObservation> set;
    for (size_t c = 0; c < per_camera.size(); ++c) {
      auto it = per_camera[c].find(name);
      set.push_back(it != per_camera[c].end()
                        ? it->second
                        : BoardObservation{v.cameras[c] + "/" + name + " (missing)", {}, {}});
    }
    v.sets.push_back(std::move(set));
  }
  return v;
}

Result<RigCalibration> CalibrateRig(const RigViews& views, const RigCalibrationOptions& o) {
  CVBAR_RETURN_IF_ERROR(o.Check());
  const auto start = Clock::now();
  const size_t n_cam = views.cameras.size();
  if (n_cam < 2 || views.sizes.size() != n_cam)
    return InvalidArgument("rig: needs 2 or more cameras, each with its image size");
  const size_t n_sets = views.sets.size();

  // 1-2. Intrinsics per camera, then every kept view's board pose.
  std::vector<BaCamera> cameras(n_cam);
  std::vector<std::string> zhang_rejected;
  std::vector<std::vector<std::optional<Rigid3d>>> camera_from_board(
      n_sets, std::vector<std::optional<Rigid3d>>(n_cam));
  for (size_t c = 0; c < n_cam; ++c) {
    std::vector<BoardObservation> mine;
    for (const auto& set : views.sets)
      if (set.size() == n_cam && ViewUsable(o.board, set[c])) mine.push_back(set[c]);
    CameraCalibrationOptions co;
    co.board = o.board;
    co.max_view_error_px = o.max_view_error_px;
    co.min_views = o.min_views;
    Result<CameraCalibration> zhang = CalibrateCameraViews(mine, views.sizes[c], co);
    if (!zhang.ok())
      return Status(zhang.status().code(), views.cameras[c] + ": " + zhang.status().message());
    Eigen::Matrix3d K;
    cv::cv2eigen(zhang->camera_matrix, K);
    Vector5d d;
    for (int i = 0; i < 5; ++i) d(i) = zhang->distortion_coefficients.at<double>(i);
    cameras[c] = {views.cameras[c], views.sizes[c], ToIntrinsics9(K, d), Rigid3d()};
    const std::set<std::string> kept(zhang->views.begin(), zhang->views.end());
    for (const RejectedView& r : zhang->rejected)
      zhang_rejected.push_back(r.name + ": intrinsics: " + r.reason);
    for (size_t k = 0; k < n_sets; ++k) {
      const BoardObservation& b = views.sets[k][c];
      if (!ViewUsable(o.board, b) || !kept.count(b.name)) continue;
      cv::Mat rvec, tvec;
      if (cv::solvePnP(ObjectPointsOf(o.board, b), b.corners, zhang->camera_matrix,
                       zhang->distortion_coefficients, rvec, tvec))
        camera_from_board[k][c] = FromRvecTvec(rvec, tvec);
    }
  }
  const double zhang_s = Since(start);

  // Camera poses, chained from camera 0 over the most shared sets.
  std::vector<bool> placed(n_cam, false);
  placed[0] = true;
  for (size_t round = 1; round < n_cam; ++round) {
    size_t best_c = 0, best_p = 0, best_shared = 0;
    for (size_t c = 0; c < n_cam; ++c) {
      if (placed[c]) continue;
      for (size_t p = 0; p < n_cam; ++p) {
        if (!placed[p]) continue;
        size_t shared = 0;
        for (size_t k = 0; k < n_sets; ++k)
          shared += camera_from_board[k][c] && camera_from_board[k][p];
        if (shared > best_shared) std::tie(best_c, best_p, best_shared) = {c, p, shared};
      }
    }
    if (best_shared == 0) {
      for (size_t c = 0; c < n_cam; ++c)
        if (!placed[c])
          return FailedPrecondition(views.cameras[c] +
                                    ": shares no board view with the other cameras");
    }
    std::vector<Rigid3d> candidates;
    for (size_t k = 0; k < n_sets; ++k)
      if (camera_from_board[k][best_c] && camera_from_board[k][best_p])
        candidates.push_back(*camera_from_board[k][best_c] *
                             camera_from_board[k][best_p]->Inverse() *
                             cameras[best_p].camera_from_rig);
    cameras[best_c].camera_from_rig = MedoidPose(candidates);
    placed[best_c] = true;
  }

  // Board poses from the first camera that saw each set; the observations.
  RigCalibration result;
  std::vector<Rigid3d> rig_from_board(n_sets);
  for (size_t k = 0; k < n_sets; ++k) {
    bool have = false;
    for (size_t c = 0; c < n_cam; ++c) {
      if (!camera_from_board[k][c]) continue;
      if (!have)
        rig_from_board[k] = cameras[c].camera_from_rig.Inverse() * *camera_from_board[k][c];
      have = true;
      const BoardObservation& b = views.sets[k][c];
      BaObservation ob{b.name,
                       static_cast<int>(c),
                       static_cast<int>(k),
                       b.ids.empty() ? AllIds(b.corners.size()) : b.ids,
                       {}};
      for (const cv::Point2f& p : b.corners) ob.pixels.emplace_back(p.x, p.y);
      result.observations.push_back(std::move(ob));
    }
  }

  // 3. The bundle adjustment.
  const auto ba_start = Clock::now();
  Result<BaResult> ba =
      BundleAdjust(BaBoardOf(o.board), cameras, rig_from_board, result.observations, o.ba);
  if (!ba.ok()) return ba.status();
  result.ba = std::move(*ba);
  result.rejected = zhang_rejected;
  result.rejected.insert(result.rejected.end(), result.ba.rejected.begin(),
                         result.ba.rejected.end());
  const double ba_s = Since(ba_start);

  // 4-5. OpenCV's stereo result on the same corners; the uncertainty.
  if (n_cam == 2)
    CompareWithOpenCv(o.board, cameras, result, &result.opencv_rms_px,
                      &result.ba_rms_on_opencv_views_px);
  if (o.ba.covariance) {
    for (double d : kWorkingDistancesM) {
      Result<PointUncertainty> u =
          TriangulationUncertainty(result.ba, WorkingPoint(result.ba.cameras, d));
      if (u.ok()) result.working_points.push_back(*u);
    }
  }
  result.seconds = {zhang_s, ba_s, Since(start)};
  return result;
}

Rig RigOf(const BaResult& ba) {
  Rig rig;
  for (const BaCamera& c : ba.cameras) rig.cameras.push_back(CameraModelOf(c));
  return rig;
}

Result<RigCalibration> RunRigCalibration(const RigCalibrationOptions& o) {
  CVBAR_RETURN_IF_ERROR(o.Check());
  Result<RigViews> views = o.recording.empty()
                               ? LoadRigViews(o.images, o.board)
                               : LoadRecordingViewSets(o.recording, o.cameras, o.board);
  if (!views.ok()) return views.status();
  Result<RigCalibration> c = CalibrateRig(*views, o);
  if (!c.ok()) return c.status();
  // The report first: if it cannot be written, no rig is left behind.
  if (!o.report.empty()) CVBAR_RETURN_IF_ERROR(WriteRigReport(*c, o.report));
  CVBAR_RETURN_IF_ERROR(SaveRig(RigOf(c->ba), o.out));
  return c;
}

Status WriteRigReport(const RigCalibration& c, const std::string& path) {
  const BaResult& ba = c.ba;
  constexpr int kPanelWidth = 480;
  // Residual vectors drawn ~10 px long at the RMS: x200 for synthetic
  // corners, x50 for a real board's.
  const double kResidualScale =
      std::clamp(std::round(10.0 / std::max(ba.rms_after_px, 1e-3) / 10) * 10, 10.0, 500.0);
  std::vector<cv::Mat> panels;
  for (size_t cam = 0; cam < ba.cameras.size(); ++cam) {
    const BaCamera& bc = ba.cameras[cam];
    const double s = static_cast<double>(kPanelWidth) / bc.image_size.width;
    const cv::Size size(kPanelWidth, static_cast<int>(std::lround(bc.image_size.height * s)));
    // Uncertainty map at 1.5 m as the background, colour-coded 0..max.
    const cv::Mat map = ProjectionUncertaintyMap(ba, static_cast<int>(cam), 1.5, 16);
    // Colour scale clipped at 4 x the median, so the well-covered middle
    // shows its structure next to the extrapolated corners.
    double max_px = 0;
    cv::minMaxLoc(map, nullptr, &max_px);
    std::vector<double> cells(map.begin<float>(), map.end<float>());
    const double scale = std::min(max_px, 4 * Median(cells));
    cv::Mat grey, colour;
    map.convertTo(grey, CV_8U, scale > 0 ? 255.0 / scale : 0);
    cv::resize(grey, grey, size, 0, 0, cv::INTER_LINEAR);
    cv::applyColorMap(grey, colour, cv::COLORMAP_VIRIDIS);
    cv::Mat panel = colour * 0.45;
    for (size_t k = 0; k < c.observations.size(); ++k) {
      const BaObservation& o = c.observations[k];
      if (o.camera != static_cast<int>(cam)) continue;
      for (size_t i = 0; i < o.pixels.size(); ++i) {
        const cv::Point2d p(o.pixels[i].x() * s, o.pixels[i].y() * s);
        const bool good = ba.observation_kept[k] && ba.inlier[k][i];
        const cv::Scalar col = good ? cv::Scalar(255, 255, 255) : cv::Scalar(0, 0, 255);
        cv::circle(panel, p, 1, col, -1, cv::LINE_AA);
        if (!ba.observation_kept[k]) continue;
        const Eigen::Vector2d r = ba.residual[k][i] * kResidualScale * s;
        cv::line(panel, p, p + cv::Point2d(r.x(), r.y()), good ? cv::Scalar(0, 255, 255) : col, 1,
                 cv::LINE_AA);
      }
    }
    char line[160];
    std::snprintf(line, sizeof line, "%s  f %.1f  c (%.1f, %.1f)  sigma@1.5m %.3f..%.3f px",
                  bc.name.c_str(), bc.intrinsics(0), bc.intrinsics(2), bc.intrinsics(3),
                  *std::min_element(cells.begin(), cells.end()), max_px);
    cv::putText(panel, line, {6, 16}, cv::FONT_HERSHEY_SIMPLEX, 0.42, {255, 255, 255}, 1,
                cv::LINE_AA);
    panels.push_back(panel);
  }
  std::vector<std::string> text;
  char line[200];
  std::snprintf(line, sizeof line,
                "bundle adjustment: RMS %.4f px (start %.4f px), %d corners, %d outlier corners, "
                "%zu views rejected",
                ba.rms_after_px, ba.rms_before_px, ba.corners_used, ba.corners_rejected,
                ba.rejected.size());
  text.push_back(line);
  if (c.opencv_rms_px >= 0) {
    std::snprintf(line, sizeof line,
                  "same corners: bundle adjustment %.4f px, cv::stereoCalibrate %.4f px",
                  c.ba_rms_on_opencv_views_px, c.opencv_rms_px);
    text.push_back(line);
  }
  std::snprintf(line, sizeof line, "board warp: x %.3f mm, y %.3f mm (peak %.3f mm)",
                ba.warp.x * 1000, ba.warp.y * 1000, ba.warp.PeakM() * 1000);
  text.push_back(line);
  for (const PointUncertainty& u : c.working_points) {
    std::snprintf(line, sizeof line,
                  "triangulation 1-sigma at %.1f m: %.3f mm (worst axis %.3f mm), %d cameras",
                  (u.point_in_rig - WorkingPoint(ba.cameras, 0)).norm(), u.RadiusMm(),
                  u.WorstAxisMm(), u.cameras);
    text.push_back(line);
  }
  std::snprintf(line, sizeof line,
                "residual vectors x%.0f (yellow), outliers red; background: projection 1-sigma, "
                "clipped at 4 x median",
                kResidualScale);
  text.push_back(line);
  const int cols = std::min<int>(2, static_cast<int>(panels.size()));
  const int rows = (static_cast<int>(panels.size()) + cols - 1) / cols;
  const int panel_h = panels[0].rows;
  cv::Mat report(rows * panel_h + 22 * static_cast<int>(text.size()) + 10, cols * kPanelWidth,
                 CV_8UC3, cv::Scalar(30, 30, 30));
  for (size_t p = 0; p < panels.size(); ++p) {
    const int r = static_cast<int>(p) / cols, q = static_cast<int>(p) % cols;
    cv::Mat dst = report(
        cv::Rect(q * kPanelWidth, r * panel_h, kPanelWidth, std::min(panel_h, panels[p].rows)));
    panels[p](cv::Rect(0, 0, kPanelWidth, dst.rows)).copyTo(dst);
  }
  for (size_t t = 0; t < text.size(); ++t)
    cv::putText(report, text[t], {8, rows * panel_h + 20 + 22 * static_cast<int>(t)},
                cv::FONT_HERSHEY_SIMPLEX, 0.45, {230, 230, 230}, 1, cv::LINE_AA);
  return WritePngAtomic(report, path);
}

}  // namespace cvbar
