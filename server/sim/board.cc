#include "server/sim/board.h"

#include <cassert>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>

namespace cvbar {
namespace {

// OpenCV's 5-coefficient distortion of an ideal normalised point.
Eigen::Vector2d Distort(const Vector5d& d, double x, double y) {
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]));
  return {x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x),
          y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y};
}

// Inverts Distort by fixed-point iteration (OpenCV's scheme, run to
// convergence: 1e-14 in normalised units is ~1e-11 px).
cv::Point2d Undistort(const Vector5d& d, double xd, double yd) {
  double x = xd, y = yd;
  for (int it = 0; it < 100; ++it) {
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]));
    const double dx = 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x);
    const double dy = d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y;
    const double nx = (xd - dx) / radial, ny = (yd - dy) / radial;
    const bool done = std::abs(nx - x) + std::abs(ny - y) < 1e-14;
    x = nx;
    y = ny;
    if (done) break;
  }
  return {x, y};
}

Status Bad(const std::string& field, const std::string& why) {
  return InvalidArgument(field + ": " + why);
}

}  // namespace

Status BoardRenderOptions::Check() const {
  if (supersample < 1 || supersample > 8) return Bad("supersample", "must be in [1, 8]");
  if (!(blur_sigma_px >= 0 && blur_sigma_px <= 10))
    return Bad("blur_sigma_px", "must be in [0, 10]");
  if (!(noise_sigma >= 0 && noise_sigma <= 50)) return Bad("noise_sigma", "must be in [0, 50]");
  for (int g : {black, white, background})
    if (g < 0 || g > 255) return Bad("grey level", "must be in [0, 255]");
  return OkStatus();
}

bool BoardView::AllCornersInImage() const {
  for (bool b : corner_in_image)
    if (!b) return false;
  return true;
}

Status TexturedBoard::Check() const {
  if (texture.empty() || texture.type() != CV_8UC1) return Bad("texture", "must be CV_8UC1");
  if (!(metres_per_texel > 0 && metres_per_texel < 1))
    return Bad("metres_per_texel", "must be in (0, 1)");
  if (!origin_texel.allFinite()) return Bad("origin_texel", "must be finite");
  return OkStatus();
}

BoardRenderer::BoardRenderer(const CameraModel& camera, const BoardSpec& board,
                             const BoardRenderOptions& options)
    : camera_(camera), board_(board), options_(options) {
  assert(board_.Check().ok() && board_.kind == BoardKind::kChessboard);
  corners_ = board_.Corners();
  PrecomputeRays();
}

BoardRenderer::BoardRenderer(const CameraModel& camera, TexturedBoard board,
                             const BoardRenderOptions& options)
    : camera_(camera), options_(options), textured_(true), texture_(std::move(board)) {
  assert(texture_.Check().ok());
  corners_ = texture_.corners;
  PrecomputeRays();
}

void BoardRenderer::PrecomputeRays() {
  assert(options_.Check().ok());
  assert(camera_.width > 0 && camera_.height > 0);
  const int s = options_.supersample;
  const int w = camera_.width * s, h = camera_.height * s;
  const double fx = camera_.K(0, 0), fy = camera_.K(1, 1), cx = camera_.K(0, 2),
               cy = camera_.K(1, 2), skew = camera_.K(0, 1);
  sample_rays_.resize(static_cast<size_t>(w) * h);
  for (int y = 0; y < h; ++y) {
    // Sample centres: pixel (u, v) covers [u - 0.5, u + 0.5] (OpenCV's
    // convention: integer coordinates are pixel centres).
    const double v = (y + 0.5) / s - 0.5;
    const double yd = (v - cy) / fy;
    for (int x = 0; x < w; ++x) {
      const double u = (x + 0.5) / s - 0.5;
      const double xd = (u - cx - skew * yd) / fx;
      sample_rays_[static_cast<size_t>(y) * w + x] = Undistort(camera_.distortion, xd, yd);
    }
  }
}

std::vector<Eigen::Vector2d> BoardRenderer::ProjectCorners(const Rigid3d& camera_from_board,
                                                           std::vector<bool>* in_image) const {
  std::vector<Eigen::Vector2d> out;
  if (in_image) in_image->clear();
  for (const Eigen::Vector3d& c : corners_) {
    const Eigen::Vector3d p = camera_from_board * c;
    Eigen::Vector2d px(-1, -1);
    bool inside = false;
    if (p.z() > 0) {
      const Eigen::Vector2d d = Distort(camera_.distortion, p.x() / p.z(), p.y() / p.z());
      px = Eigen::Vector2d(camera_.K(0, 0) * d.x() + camera_.K(0, 1) * d.y() + camera_.K(0, 2),
                           camera_.K(1, 1) * d.y() + camera_.K(1, 2));
      inside =
          px.x() >= 0 && px.y() >= 0 && px.x() <= camera_.width - 1 && px.y() <= camera_.height - 1;
    }
    out.push_back(px);
    if (in_image) in_image->push_back(inside);
  }
  return out;
}

BoardView BoardRenderer::Render(const Rigid3d& camera_from_board, uint64_t seed) const {
  const int s = options_.supersample;
  const int w = camera_.width, h = camera_.height, ws = w * s;
  // The board plane maps to normalised camera coordinates by the homography
  // H = [r1 r2 t]; its inverse takes a sample's ray back to board metres.
  Eigen::Matrix3d H;
  const Eigen::Matrix3d R = camera_from_board.RotationMatrix();
  H << R.col(0), R.col(1), camera_from_board.translation;
  const Eigen::Matrix3d Hinv = H.inverse();
  const double sq = board_.square_m, m = board_.margin_squares * sq;
  const double x_end = board_.cols * sq, y_end = board_.rows * sq;
  const float black = options_.black, white = options_.white, bg = options_.background;
  // Textured boards: grey level of texel value t is black + t * tex_scale.
  const float tex_scale = (white - black) / 255.0f;
  const double inv_mpt = textured_ ? 1.0 / texture_.metres_per_texel : 0.0;
  const int tw = texture_.texture.cols, th = texture_.texture.rows;

  cv::Mat grey(h, w, CV_32F);
  const float inv_n = 1.0f / (s * s);
  for (int v = 0; v < h; ++v) {
    float* row = grey.ptr<float>(v);
    for (int u = 0; u < w; ++u) {
      float sum = 0;
      for (int sy = 0; sy < s; ++sy) {
        const cv::Point2d* rays = &sample_rays_[static_cast<size_t>(v * s + sy) * ws + u * s];
        for (int sx = 0; sx < s; ++sx) {
          const Eigen::Vector3d b = Hinv * Eigen::Vector3d(rays[sx].x, rays[sx].y, 1.0);
          float g = bg;
          if (b.z() > 0 && textured_) {
            const double tx = b.x() / b.z() * inv_mpt + texture_.origin_texel.x();
            const double ty = b.y() / b.z() * inv_mpt + texture_.origin_texel.y();
            if (tx >= 0 && ty >= 0 && tx < tw && ty < th)
              g = black + tex_scale * texture_.texture.at<uint8_t>(static_cast<int>(ty),
                                                                   static_cast<int>(tx));
          } else if (b.z() > 0) {  // in front of the camera
            const double X = b.x() / b.z(), Y = b.y() / b.z();
            if (X >= -sq && X < x_end && Y >= -sq && Y < y_end) {
              const int a = static_cast<int>(std::floor(X / sq)) + 1;
              const int c = static_cast<int>(std::floor(Y / sq)) + 1;
              g = ((a + c) % 2 == 0) ? black : white;
            } else if (X >= -sq - m && X < x_end + m && Y >= -sq - m && Y < y_end + m) {
              g = white;
            }
          }
          sum += g;
        }
      }
      row[u] = sum * inv_n;
    }
  }
  if (options_.blur_sigma_px > 0)
    cv::GaussianBlur(grey, grey, cv::Size(0, 0), options_.blur_sigma_px, options_.blur_sigma_px,
                     cv::BORDER_REPLICATE);
  if (options_.noise_sigma > 0) {
    cv::Mat noise(h, w, CV_32F);
    cv::RNG rng(seed);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, options_.noise_sigma);
    grey += noise;
  }
  BoardView view;
  grey.convertTo(view.image, CV_8U);  // rounds and saturates
  if (options_.colour) cv::cvtColor(view.image, view.image, cv::COLOR_GRAY2BGR);
  view.corners = ProjectCorners(camera_from_board, &view.corner_in_image);
  return view;
}

Result<std::vector<Rigid3d>> VariedBoardPoses(const CameraModel& camera, const BoardSpec& board,
                                              int n, uint64_t seed, double max_tilt_deg) {
  if (Status st = board.Check(); !st.ok()) return st;
  if (board.kind == BoardKind::kCharuco) {
    BoardSpec inner;
    inner.cols = board.cols - 1;
    inner.rows = board.rows - 1;
    inner.square_m = board.square_m;
    inner.margin_squares = board.margin_squares;
    Result<std::vector<Rigid3d>> poses = VariedBoardPoses(camera, inner, n, seed, max_tilt_deg);
    if (!poses.ok()) return poses.status();
    const Rigid3d first_corner =
        Rigid3d::Translation(Eigen::Vector3d(-board.square_m, -board.square_m, 0));
    for (Rigid3d& p : *poses) p = p * first_corner;
    return poses;
  }
  if (n < 0 || n > 10000) return Bad("n", "must be in [0, 10000]");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  auto uniform = [&](double lo, double hi) { return lo + (hi - lo) * unit(rng); };
  const double deg = M_PI / 180.0;
  const double sq = board.square_m, m = board.margin_squares * sq;
  const Eigen::Vector3d centre((board.cols - 1) * sq / 2, (board.rows - 1) * sq / 2, 0);
  // The outline of the board (margin included), sampled along each edge:
  // with lens distortion edges bend, so corners alone do not bound it.
  std::vector<Eigen::Vector3d> outline;
  const double x0 = -sq - m, y0 = -sq - m, x1 = board.cols * sq + m, y1 = board.rows * sq + m;
  for (int k = 0; k <= 16; ++k) {
    const double f = k / 16.0;
    outline.emplace_back(x0 + f * (x1 - x0), y0, 0);
    outline.emplace_back(x0 + f * (x1 - x0), y1, 0);
    outline.emplace_back(x0, y0 + f * (y1 - y0), 0);
    outline.emplace_back(x1, y0 + f * (y1 - y0), 0);
  }
  CameraModel cam = camera;
  const double edge = 4.0;
  std::vector<Rigid3d> poses;
  for (int tries = 0; static_cast<int>(poses.size()) < n; ++tries) {
    if (tries > 1000 * (n + 1))
      return InvalidArgument("board poses: a " + std::to_string(board.cols) + "x" +
                             std::to_string(board.rows) + " board of " + std::to_string(sq) +
                             " m squares does not fit in the view");
    const double distance = uniform(0.5, 1.5);
    const Eigen::Vector3d ray((uniform(0, camera.width) - camera.K(0, 2)) / camera.K(0, 0),
                              (uniform(0, camera.height) - camera.K(1, 2)) / camera.K(1, 1), 1);
    const Eigen::Vector3d centre_in_camera = ray.normalized() * distance;
    // Tilt: up to max_tilt_deg away from facing the camera, about an axis in
    // the image plane; then a turn in the board's own plane.
    const double axis_angle = uniform(0, 2 * M_PI);
    const Eigen::Vector3d axis(std::cos(axis_angle), std::sin(axis_angle), 0);
    const Eigen::Quaterniond q =
        Eigen::AngleAxisd(uniform(0, max_tilt_deg) * deg, axis) *
        Eigen::AngleAxisd(uniform(-30, 30) * deg, Eigen::Vector3d::UnitZ());
    const Rigid3d camera_from_board(q, centre_in_camera - q * centre);
    cam.camera_from_world = camera_from_board;
    bool fits = true;
    for (const Eigen::Vector3d& p : outline) {
      Eigen::Vector2d px;
      if (!cam.Project(p, &px) || px.x() < edge || px.y() < edge ||
          px.x() > camera.width - 1 - edge || px.y() > camera.height - 1 - edge) {
        fits = false;
        break;
      }
    }
    if (fits) poses.push_back(camera_from_board);
  }
  return poses;
}

}  // namespace cvbar
