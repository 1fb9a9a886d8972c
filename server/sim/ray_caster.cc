// The synthetic rig's camera renderer: per camera, the scene's spheres,
// ellipsoids (markers, heads) and boards projected to boxes and ray cast per
// pixel with shading, lines of sight and the sensor noise (the noise tables
// are sensor_noise.h's, the occluding cards' placement ray_caster_cards.cc).
// Longer than 400 lines because the primitives, the per-camera scene
// and the render loop share one set of inlined intersection routines on the
// hot path.
#include "server/sim/ray_caster.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "server/sim/hash.h"
#include "server/sim/pixel_rays.h"
#include "server/sim/sensor_noise.h"

namespace cvbar {

namespace {

constexpr double kPi = std::numbers::pi;

using Vec3 = Eigen::Vector3d;
using Colour = Eigen::Vector3d;  // BGR, 0..255 floating

Colour ToColour(const cv::Vec3b& c) { return Colour(c[0], c[1], c[2]); }

// Primitives in one camera's frame.

struct SpherePrim {
  Vec3 c;                // centre, camera frame
  double r = 0, cc = 0;  // radius; |c|^2 - r^2
  Colour albedo;
  cv::Rect box;     // pixels that may see it
  int marker = -1;  // index into the flattened marker list
};

struct EllipsoidPrim {
  Vec3 c;             // centre, camera frame
  Eigen::Matrix3d Q;  // camera_from_prop rotation (body axes = prop axes)
  Vec3 radii;
  Eigen::Matrix3d M;  // camera vector -> unit-sphere coordinates: diag(1/radii) Q^T
  Vec3 oc;            // ray origin (camera centre) in unit-sphere coordinates
  double occ = 0;     // |oc|^2 - 1
  // Shading in unit-sphere coordinates q: the normal is Q diag(1/radii) q, so
  // n.l = q . light_q and |n|^2 = sum(q_i^2 / radii_i^2).
  Vec3 light_q;
  Vec3 inv_r2;
  const SyntheticBody* body = nullptr;
  cv::Rect box;
};

// A printed chessboard (SyntheticBoard) in one camera's frame. The plane
// maps board (X, Y) to the camera frame by H = [r1 r2 t], so a ray d (z = 1)
// meets it at H^-1 d = (X, Y, 1) / s, s its depth.
struct BoardPrim {
  Eigen::Matrix3d H_inv;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;                  // the board with its margin, board metres
  double cx0 = 0, cy0 = 0, cx1 = 0, cy1 = 0, square = 0;  // the checker area
  double black = 0, white = 0;  // shaded grey of the side the camera sees (back: both)
  cv::Rect box;
};

struct Hit {
  double s = 1e30;  // ray parameter (= depth, the ray has z = 1)
  int kind = 0;     // 0 none, 1 sphere, 2 ellipsoid, 3 board
  int index = -1;
  double x = 0, y = 0;  // a board's hit, board metres
};

inline void HitSphere(const SpherePrim& p, const Vec3& d, double dd, int index, Hit* hit) {
  const double b = d.dot(p.c);
  const double disc = b * b - dd * p.cc;
  if (disc < 0) return;
  const double s = (b - std::sqrt(disc)) / dd;
  if (s > 1e-9 && s < hit->s) *hit = Hit{s, 1, index};
}

inline void HitEllipsoid(const EllipsoidPrim& e, const Vec3& d, int index, Hit* hit) {
  const Vec3 dp = e.M * d;
  const double a = dp.squaredNorm(), b = e.oc.dot(dp);
  const double disc = b * b - a * e.occ;
  if (disc < 0) return;
  const double s = (-b - std::sqrt(disc)) / a;
  if (s > 1e-9 && s < hit->s) *hit = Hit{s, 2, index};
}

inline void HitBoard(const BoardPrim& p, const Vec3& d, int index, Hit* hit) {
  const Vec3 b = p.H_inv * d;
  if (!(b.z() * hit->s > 1.0)) return;  // behind the camera, or not nearer (s = 1 / b.z)
  const double s = 1.0 / b.z(), x = b.x() * s, y = b.y() * s;
  if (x < p.x0 || x >= p.x1 || y < p.y0 || y >= p.y1) return;
  *hit = Hit{s, 3, index, x, y};
}

// The grey of a board hit: a square's, or the margin's white.
inline double BoardGrey(const BoardPrim& p, const Hit& h) {
  if (h.x < p.cx0 || h.x >= p.cx1 || h.y < p.cy0 || h.y >= p.cy1) return p.white;
  const int a = static_cast<int>(std::floor(h.x / p.square)) + 1;
  const int c = static_cast<int>(std::floor(h.y / p.square)) + 1;
  return (a + c) % 2 == 0 ? p.black : p.white;
}

// Exact pixel bounding box (plus a pixel of margin, clipped to the image) of
// the ellipsoid {X : (X - c)^T A (X - c) <= 1} in the camera frame, from its
// image dual conic C* = K (A^-1 - c c^T) K^T: the tangent lines u = x solve
// C*00 - 2 x C*02 + x^2 C*22 = 0 (v likewise). False when the ellipsoid is not
// wholly in front of the camera (C*22 >= 0).
bool ProjectedEllipsoidBox(const Eigen::Matrix3d& K, const Vec3& c, const Eigen::Matrix3d& A_inv,
                           int width, int height, cv::Rect* box) {
  const Eigen::Matrix3d C = K * (A_inv - c * c.transpose()) * K.transpose();
  if (C(2, 2) >= -1e-12) return false;
  const double du = C(0, 2) * C(0, 2) - C(0, 0) * C(2, 2);
  const double dv = C(1, 2) * C(1, 2) - C(1, 1) * C(2, 2);
  if (du < 0 || dv < 0) return false;
  const double ua = (C(0, 2) + std::sqrt(du)) / C(2, 2), ub = (C(0, 2) - std::sqrt(du)) / C(2, 2);
  const double va = (C(1, 2) + std::sqrt(dv)) / C(2, 2), vb = (C(1, 2) - std::sqrt(dv)) / C(2, 2);
  const int x0 = std::max(0, static_cast<int>(std::floor(std::min(ua, ub) - 1)));
  const int y0 = std::max(0, static_cast<int>(std::floor(std::min(va, vb) - 1)));
  const int x1 = std::min(width - 1, static_cast<int>(std::ceil(std::max(ua, ub) + 1)));
  const int y1 = std::min(height - 1, static_cast<int>(std::ceil(std::max(va, vb) + 1)));
  *box = (x1 >= x0 && y1 >= y0) ? cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1) : cv::Rect();
  return true;
}

Colour HeadAlbedo(const EllipsoidPrim& e, const Vec3& unit, double ipd) {
  const SyntheticBody& b = *e.body;
  // Point on the head in the prop (head) frame.
  const Vec3 p = b.centre_in_prop + unit.cwiseProduct(b.radii_m);
  if (unit.y() > 0.5 || unit.z() > 0.25) return Colour(35, 45, 62);  // hair
  if (unit.z() < 0) {
    for (const double ex : {-0.5 * ipd, 0.5 * ipd}) {
      const double r2 = (p.x() - ex) * (p.x() - ex) + (p.y() + 0.002) * (p.y() + 0.002);
      if (r2 < 0.021 * 0.021) return Colour(58, 52, 50);  // lens
      if (r2 < 0.025 * 0.025) return Colour(22, 22, 24);  // rim
    }
    if (std::abs(p.x()) < 0.012 && std::abs(p.y()) < 0.004) return Colour(22, 22, 24);  // bridge
    const double mx = p.x() / 0.024, my = (p.y() + 0.062) / 0.007;
    if (mx * mx + my * my < 1.0) return Colour(105, 108, 178);  // lips
  }
  return ToColour(b.colour_bgr);
}

struct IllumGains {
  double g[3] = {1, 1, 1};
  bool identity() const { return g[0] == 1 && g[1] == 1 && g[2] == 1; }
};

// Everything one camera sees at one instant, built once per (camera, t).
struct CameraScene {
  std::vector<SpherePrim> spheres;
  std::vector<EllipsoidPrim> ellipsoids;
  std::vector<BoardPrim> boards;
  Vec3 light;  // towards the light, camera frame, unit
};

// The board as this camera sees it; false when it is edge-on or wholly
// behind the camera or outside the image.
bool BuildBoardPrim(const CameraModel& cam, const SyntheticBoard& b,
                    const Eigen::Isometry3d& camera_from_prop, const Vec3& light, double ambient,
                    BoardPrim* out) {
  const BoardSpec& spec = b.spec;
  const double sq = spec.square_m, m = spec.margin_squares * sq;
  BoardPrim p;
  p.square = sq;
  p.cx0 = -sq, p.cy0 = -sq, p.cx1 = spec.cols * sq, p.cy1 = spec.rows * sq;
  p.x0 = p.cx0 - m, p.y0 = p.cy0 - m, p.x1 = p.cx1 + m, p.y1 = p.cy1 + m;
  const Eigen::Matrix3d R = camera_from_prop.linear();
  Eigen::Matrix3d H;
  H << R.col(0), R.col(1), camera_from_prop.translation();
  if (std::abs(H.determinant()) < 1e-12) return false;  // the camera is in its plane
  p.H_inv = H.inverse();
  // The printed side faces -z: the camera sees it when it is on that side.
  const Vec3 normal = R.col(2);
  const bool front = normal.dot(camera_from_prop.translation()) > 0;
  const double shade =
      ambient + (1 - ambient) * std::max(0.0, (front ? -normal : normal).dot(light));
  p.black = (front ? b.black : b.back) * shade;
  p.white = (front ? b.white : b.back) * shade;
  // The box: the outline's corners projected, or the whole image when the
  // board reaches behind the camera.
  double u0 = 1e30, v0 = 1e30, u1 = -1e30, v1 = -1e30;
  int in_front = 0;
  for (const Eigen::Vector2d& c : {Eigen::Vector2d(p.x0, p.y0), Eigen::Vector2d(p.x1, p.y0),
                                   Eigen::Vector2d(p.x0, p.y1), Eigen::Vector2d(p.x1, p.y1)}) {
    const Vec3 q = camera_from_prop * Vec3(c.x(), c.y(), 0.0);
    if (q.z() <= 1e-6) continue;
    ++in_front;
    const Vec3 px = cam.K * (q / q.z());
    u0 = std::min(u0, px.x()), u1 = std::max(u1, px.x());
    v0 = std::min(v0, px.y()), v1 = std::max(v1, px.y());
  }
  if (in_front == 0) return false;
  if (in_front < 4) u0 = 0, v0 = 0, u1 = cam.width - 1, v1 = cam.height - 1;
  const int x0 = std::max(0, static_cast<int>(std::floor(u0 - 1)));
  const int y0 = std::max(0, static_cast<int>(std::floor(v0 - 1)));
  const int x1 = std::min(cam.width - 1, static_cast<int>(std::ceil(u1 + 1)));
  const int y1 = std::min(cam.height - 1, static_cast<int>(std::ceil(v1 + 1)));
  if (x1 < x0 || y1 < y0) return false;
  p.box = cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1);
  *out = p;
  return true;
}

CameraScene BuildCameraScene(const CameraModel& cam, const SyntheticScene& scene,
                             const std::vector<Rigid3d>& world_from_props,
                             const RayCastOptions& opt) {
  CameraScene cs;
  cs.light = (cam.camera_from_world.RotationMatrix() * opt.light_towards_in_world).normalized();
  int marker_index = 0;
  for (size_t i = 0; i < scene.props.size(); ++i) {
    const SyntheticProp& prop = scene.props[i];
    // The hot path multiplies by a matrix, taken once per prop, camera and frame.
    const Eigen::Isometry3d camera_from_prop =
        cam.camera_from_world.ToIsometry() * world_from_props[i].ToIsometry();
    for (const auto& m : prop.markers) {
      SpherePrim s;
      s.c = camera_from_prop * m.position_in_prop;
      s.r = m.radius_m;
      s.cc = s.c.squaredNorm() - s.r * s.r;
      s.albedo = ToColour(m.colour_bgr);
      s.marker = marker_index++;
      if (s.cc > 0 && ProjectedEllipsoidBox(cam.K, s.c, Eigen::Matrix3d::Identity() * s.r * s.r,
                                            cam.width, cam.height, &s.box)) {
        cs.spheres.push_back(s);
      }
    }
    for (const auto& b : prop.bodies) {
      EllipsoidPrim e;
      e.body = &b;
      e.c = camera_from_prop * b.centre_in_prop;
      e.Q = camera_from_prop.linear();
      e.radii = b.radii_m;
      e.M = e.radii.cwiseInverse().asDiagonal() * e.Q.transpose();
      e.oc = -(e.M * e.c);
      e.occ = e.oc.squaredNorm() - 1.0;
      e.light_q = e.radii.cwiseInverse().cwiseProduct(e.Q.transpose() * cs.light);
      e.inv_r2 = e.radii.cwiseAbs2().cwiseInverse();
      const Eigen::Matrix3d A_inv = e.Q * e.radii.cwiseAbs2().asDiagonal() * e.Q.transpose();
      if (e.occ > 0 && ProjectedEllipsoidBox(cam.K, e.c, A_inv, cam.width, cam.height, &e.box)) {
        cs.ellipsoids.push_back(e);
      }
    }
    for (const SyntheticBoard& b : prop.boards) {
      BoardPrim bp;
      if (BuildBoardPrim(cam, b, camera_from_prop, cs.light, opt.ambient, &bp))
        cs.boards.push_back(bp);
    }
  }
  return cs;
}

Colour ShadeEllipsoid(const EllipsoidPrim& e, const Vec3& d, double s, const Vec3& light,
                      double ambient, double ipd) {
  const Vec3 unit = e.oc + s * (e.M * d);  // unit-sphere coordinates = body-local / radii
  const double n_dot_l = unit.dot(e.light_q) / std::sqrt(unit.cwiseAbs2().dot(e.inv_r2));
  const Colour albedo = e.body->style == SyntheticBody::Style::kHead ? HeadAlbedo(e, unit, ipd)
                                                                     : ToColour(e.body->colour_bgr);
  return albedo * (ambient + (1 - ambient) * std::max(0.0, n_dot_l));
}

Colour ShadeSphere(const SpherePrim& sp, const Vec3& d, double s, const Vec3& light,
                   double ambient) {
  const Vec3 n = (s * d - sp.c) / sp.r;
  return sp.albedo * (ambient + (1 - ambient) * std::max(0.0, n.dot(light)));
}

// The world centre of the scene's marker `name`, as the ground truth has it.
inline uint8_t ToByte(double v) {  // round half up, saturate
  return static_cast<uint8_t>(v <= 0.0 ? 0 : v >= 254.5 ? 255 : static_cast<int>(v + 0.5));
}

}  // namespace

RayCaster::RayCaster(CameraModel model, int camera, cv::Mat background, RayCastOptions options)
    : model_(std::move(model)),
      camera_(camera),
      background_(std::move(background)),
      options_(std::move(options)) {
  CVBAR_CHECK(background_.type() == CV_8UC3 && background_.cols == model_.width &&
              background_.rows == model_.height);
}

std::vector<bool> RayCaster::ClearLinesOfSight(const SyntheticScene& scene,
                                               const std::vector<Rigid3d>& world_from_props) const {
  CVBAR_CHECK(world_from_props.size() == scene.props.size());
  const CameraScene cs = BuildCameraScene(model_, scene, world_from_props, options_);
  std::vector<bool> clear;
  int k = 0;  // the marker's index in the flattened list, as SpherePrim::marker
  for (size_t i = 0; i < scene.props.size(); ++i) {
    for (const SyntheticMarker& m : scene.props[i].markers) {
      const Vec3 pc = model_.camera_from_world * (world_from_props[i] * m.position_in_prop);
      bool ok = false;
      if (pc.z() > 1e-6) {
        // Line of sight to the sphere's nearest point, against everything else.
        const Vec3 d = pc / pc.z();
        const double s_near = pc.z() * (1.0 - m.radius_m / pc.norm());
        Hit hit;
        for (size_t e = 0; e < cs.ellipsoids.size(); ++e)
          HitEllipsoid(cs.ellipsoids[e], d, static_cast<int>(e), &hit);
        for (size_t b = 0; b < cs.boards.size(); ++b)
          HitBoard(cs.boards[b], d, static_cast<int>(b), &hit);
        for (size_t s = 0; s < cs.spheres.size(); ++s) {
          if (cs.spheres[s].marker != k)
            HitSphere(cs.spheres[s], d, d.squaredNorm(), static_cast<int>(s), &hit);
        }
        ok = hit.s >= s_near - 1e-9;
      }
      clear.push_back(ok);
      ++k;
    }
  }
  return clear;
}

void RayCaster::Render(const SyntheticScene& scene, const std::vector<Rigid3d>& world_from_props,
                       double t_s, uint64_t frame_index, cv::Mat* out_image) const {
  CVBAR_CHECK(world_from_props.size() == scene.props.size());
  const CameraModel& cam = model_;
  const cv::Mat& bg = background_;
  const CameraScene cs = BuildCameraScene(cam, scene, world_from_props, options_);
  const PixelRays ray(cam.K);
  const double ambient = options_.ambient;
  const double ipd = scene.ipd_m;
  // The passes below draw into a per-thread working image (no allocation per
  // frame); blur and noise then write *out_image.
  thread_local cv::Mat scratch;
  bg.copyTo(scratch);
  cv::Mat& img = scratch;

  // Boards first, over the room, n x n samples per pixel of their boxes;
  // what the bodies and markers do not cover then shows this layer (a
  // board in front of them counts as a miss of theirs).
  thread_local cv::Mat board_layer;
  if (!cs.boards.empty()) {
    const int n = options_.body_supersampling;
    for (const BoardPrim& bp : cs.boards) {
      for (int v = bp.box.y; v < bp.box.y + bp.box.height; ++v) {
        auto* row = img.ptr<cv::Vec3b>(v);
        for (int u = bp.box.x; u < bp.box.x + bp.box.width; ++u) {
          const Colour under(row[u][0], row[u][1], row[u][2]);
          Colour sum = Colour::Zero();
          int n_hit = 0;
          for (int sy = 0; sy < n; ++sy) {
            for (int sx = 0; sx < n; ++sx) {
              const Vec3 d = ray(u + (sx + 0.5) / n - 0.5, v + (sy + 0.5) / n - 0.5);
              Hit h;
              for (size_t b = 0; b < cs.boards.size(); ++b)
                HitBoard(cs.boards[b], d, static_cast<int>(b), &h);
              if (h.kind != 3 || &cs.boards[static_cast<size_t>(h.index)] != &bp) continue;
              sum += Colour::Constant(BoardGrey(bp, h));
              ++n_hit;
            }
          }
          if (n_hit == 0) continue;
          sum += under * (n * n - n_hit);
          sum /= n * n;
          row[u] = cv::Vec3b(ToByte(sum[0]), ToByte(sum[1]), ToByte(sum[2]));
        }
      }
    }
    img.copyTo(board_layer);
  }
  const cv::Mat& under = cs.boards.empty() ? bg : board_layer;
  auto bg_colour = [&under](int u, int v) {
    const cv::Vec3b p = under.at<cv::Vec3b>(v, u);
    return Colour(p[0], p[1], p[2]);
  };

  // Bodies. One ray per pixel centre finds the nearest body; a pixel whose
  // four neighbours see the same body is shaded from that ray, a pixel on an
  // edge gets n x n samples (misses show the room).
  if (!cs.ellipsoids.empty()) {
    const int n = options_.body_supersampling;
    auto trace = [&](double u, double v, const Vec3& d, Hit* hit) {
      for (size_t e = 0; e < cs.ellipsoids.size(); ++e) {
        const cv::Rect& b = cs.ellipsoids[e].box;
        if (u < b.x - 0.5 || u > b.x + b.width - 0.5 || v < b.y - 0.5 || v > b.y + b.height - 0.5)
          continue;
        HitEllipsoid(cs.ellipsoids[e], d, static_cast<int>(e), hit);
      }
      for (size_t b = 0; b < cs.boards.size(); ++b)
        HitBoard(cs.boards[b], d, static_cast<int>(b), hit);
    };
    cv::Rect area = cs.ellipsoids[0].box;
    for (const auto& e : cs.ellipsoids) area |= e.box;
    const int W = area.width, H = area.height;
    thread_local std::vector<Hit> hits;
    const size_t cells = static_cast<size_t>(W) * static_cast<size_t>(H);
    if (hits.capacity() < cells) hits.reserve(std::max(cells, 2 * hits.capacity()));
    hits.resize(cells);
    for (int j = 0; j < H; ++j) {
      for (int i = 0; i < W; ++i) {
        const double u = area.x + i, v = area.y + j;
        Hit h;
        trace(u, v, ray(u, v), &h);
        hits[static_cast<size_t>(j * W + i)] = h;
      }
    }
    auto id_at = [&](int i, int j) {
      if (i < 0 || j < 0 || i >= W || j >= H) return -1;
      const Hit& h = hits[static_cast<size_t>(j * W + i)];
      return h.kind == 2 ? h.index : -1;
    };
    for (int j = 0; j < H; ++j) {
      const int v = area.y + j;
      auto* row = img.ptr<cv::Vec3b>(v);
      for (int i = 0; i < W; ++i) {
        const int u = area.x + i;
        const int id = id_at(i, j);
        if (id == id_at(i - 1, j) && id == id_at(i + 1, j) && id == id_at(i, j - 1) &&
            id == id_at(i, j + 1)) {
          if (id < 0) continue;
          const Hit& h = hits[static_cast<size_t>(j * W + i)];
          const Colour c = ShadeEllipsoid(cs.ellipsoids[static_cast<size_t>(id)], ray(u, v), h.s,
                                          cs.light, ambient, ipd);
          row[u] = cv::Vec3b(ToByte(c[0]), ToByte(c[1]), ToByte(c[2]));
          continue;
        }
        Colour sum = Colour::Zero();
        int n_hit = 0;
        for (int sy = 0; sy < n; ++sy) {
          for (int sx = 0; sx < n; ++sx) {
            const double su = u + (sx + 0.5) / n - 0.5, sv = v + (sy + 0.5) / n - 0.5;
            const Vec3 d = ray(su, sv);
            Hit h;
            trace(su, sv, d, &h);
            if (h.kind == 2) {
              sum += ShadeEllipsoid(cs.ellipsoids[static_cast<size_t>(h.index)], d, h.s, cs.light,
                                    ambient, ipd);
              ++n_hit;
            }
          }
        }
        if (n_hit == 0) continue;
        sum += bg_colour(u, v) * (n * n - n_hit);
        sum /= n * n;
        row[u] = cv::Vec3b(ToByte(sum[0]), ToByte(sum[1]), ToByte(sum[2]));
      }
    }
  }

  // Markers: every sample traced against all primitives near the sphere.
  {
    const int n = options_.marker_supersampling;
    std::vector<int> sph, ell, brd;
    for (const auto& target : cs.spheres) {
      if (target.box.area() == 0) continue;
      sph.clear();
      ell.clear();
      brd.clear();
      for (size_t s = 0; s < cs.spheres.size(); ++s)
        if ((cs.spheres[s].box & target.box).area() > 0) sph.push_back(static_cast<int>(s));
      for (size_t e = 0; e < cs.ellipsoids.size(); ++e)
        if ((cs.ellipsoids[e].box & target.box).area() > 0) ell.push_back(static_cast<int>(e));
      for (size_t b = 0; b < cs.boards.size(); ++b)
        if ((cs.boards[b].box & target.box).area() > 0) brd.push_back(static_cast<int>(b));
      for (int v = target.box.y; v < target.box.y + target.box.height; ++v) {
        auto* row = img.ptr<cv::Vec3b>(v);
        for (int u = target.box.x; u < target.box.x + target.box.width; ++u) {
          Colour sum = Colour::Zero();
          int misses = 0, sphere_hits = 0;
          for (int sy = 0; sy < n; ++sy) {
            for (int sx = 0; sx < n; ++sx) {
              const Vec3 d = ray(u + (sx + 0.5) / n - 0.5, v + (sy + 0.5) / n - 0.5);
              const double dd = d.squaredNorm();
              Hit hit;
              for (int s : sph) HitSphere(cs.spheres[static_cast<size_t>(s)], d, dd, s, &hit);
              for (int e : ell) HitEllipsoid(cs.ellipsoids[static_cast<size_t>(e)], d, e, &hit);
              for (int b : brd) HitBoard(cs.boards[static_cast<size_t>(b)], d, b, &hit);
              if (hit.kind == 1) {
                sum += ShadeSphere(cs.spheres[static_cast<size_t>(hit.index)], d, hit.s, cs.light,
                                   ambient);
                ++sphere_hits;
              } else if (hit.kind == 2) {
                sum += ShadeEllipsoid(cs.ellipsoids[static_cast<size_t>(hit.index)], d, hit.s,
                                      cs.light, ambient, ipd);
              } else {
                ++misses;
              }
            }
          }
          if (sphere_hits == 0) continue;  // the body pass already did this pixel
          sum += bg_colour(u, v) * misses;
          sum /= n * n;
          row[u] = cv::Vec3b(ToByte(sum[0]), ToByte(sum[1]), ToByte(sum[2]));
        }
      }
    }
  }

  // Occluder cards, with exact area coverage at their edges.
  {
    for (const PlacedCard& r : Cards(scene, world_from_props, t_s)) {
      const Colour colour = ToColour(r.colour_bgr);
      const int x0 = std::max(0, static_cast<int>(std::floor(r.x0 + 0.5)));
      const int x1 = std::min(cam.width - 1, static_cast<int>(std::floor(r.x1 + 0.5)));
      const int y0 = std::max(0, static_cast<int>(std::floor(r.y0 + 0.5)));
      const int y1 = std::min(cam.height - 1, static_cast<int>(std::floor(r.y1 + 0.5)));
      for (int v = y0; v <= y1; ++v) {
        const double cy = std::max(0.0, std::min(v + 0.5, r.y1) - std::max(v - 0.5, r.y0));
        auto* row = img.ptr<cv::Vec3b>(v);
        const double shade = 0.8 + 0.2 * (v - r.y0) / std::max(1.0, r.y1 - r.y0);
        for (int u = x0; u <= x1; ++u) {
          const double cx = std::max(0.0, std::min(u + 0.5, r.x1) - std::max(u - 0.5, r.x0));
          const double a = cx * cy;
          const Colour under(row[u][0], row[u][1], row[u][2]);
          const Colour c = under * (1 - a) + colour * shade * a;
          row[u] = cv::Vec3b(ToByte(c[0]), ToByte(c[1]), ToByte(c[2]));
        }
      }
    }
  }

  cv::Mat& out = *out_image;
  if (options_.blur_sigma_px > 0) {
    cv::GaussianBlur(img, out, cv::Size(0, 0), options_.blur_sigma_px, options_.blur_sigma_px,
                     cv::BORDER_REFLECT_101);
  } else {
    img.copyTo(out);
  }

  // Illumination gains and sensor noise in Q4 fixed point, then rounding.
  const IlluminationChange ill = scene.IlluminationAt(t_s);
  IllumGains gains;
  for (int c = 0; c < 3; ++c) gains.g[c] = ill.gain * ill.channel_gain_bgr[c];
  const bool noisy = options_.noise_sigma > 0;
  if (noisy || !gains.identity()) {
    int32_t lut[3][256];
    for (int c = 0; c < 3; ++c)
      for (int v = 0; v < 256; ++v)
        lut[c][v] = static_cast<int32_t>(std::lround(gains.g[c] * v * 16));
    // Each row takes its noise from a seeded offset into a fixed table of
    // Gaussian samples: deterministic, and one table read per value.
    const std::vector<int16_t>& table = NoiseTableQ4(noisy ? options_.noise_sigma : 0.0);
    const uint64_t state =
        Mix64(options_.seed ^ Mix64(frame_index * 0x2545f4914f6cdd1dULL ^
                                    (static_cast<uint64_t>(camera_) + 1) * 0x9e37ULL));
    const int row_len = out.cols * 3;
    CVBAR_CHECK(static_cast<size_t>(row_len) < table.size());
    const uint64_t offsets = table.size() - static_cast<size_t>(row_len) + 1;
    for (int v = 0; v < out.rows; ++v) {
      uint8_t* p = out.ptr<uint8_t>(v);
      const int16_t* t = table.data() + Mix64(state + static_cast<uint64_t>(v)) % offsets;
      int i = 0;
      if (gains.identity()) {
#if CV_SIMD128
        const cv::v_int16x8 half = cv::v_setall_s16(8);
        for (; i + 16 <= row_len; i += 16) {
          cv::v_uint16x8 lo, hi;
          cv::v_expand(cv::v_load(p + i), lo, hi);
          const cv::v_int16x8 qlo =
              (cv::v_reinterpret_as_s16(lo << 4) + cv::v_load(t + i) + half) >> 4;
          const cv::v_int16x8 qhi =
              (cv::v_reinterpret_as_s16(hi << 4) + cv::v_load(t + i + 8) + half) >> 4;
          cv::v_store(p + i, cv::v_pack_u(qlo, qhi));  // saturates to [0, 255]
        }
#endif
        for (; i < row_len; ++i) {
          p[i] = static_cast<uint8_t>(std::clamp((p[i] * 16 + t[i] + 8) >> 4, 0, 255));
        }
      } else {
        for (; i < row_len; i += 3) {
          for (int c = 0; c < 3; ++c) {
            const int32_t q = (lut[c][p[i + c]] + t[i + c] + 8) >> 4;
            p[i + c] = static_cast<uint8_t>(std::clamp(q, 0, 255));
          }
        }
      }
    }
  }
}

}  // namespace cvbar
