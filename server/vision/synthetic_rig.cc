#include "server/vision/synthetic_rig.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>
#include <opencv2/core/hal/intrin.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

namespace cvbar {

namespace {

Eigen::Isometry3d ToIsometry(const Rigid3d& a_from_b) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = a_from_b.RotationMatrix();
  T.translation() = a_from_b.translation;
  return T;
}

constexpr double kPi = 3.14159265358979323846;

// SplitMix64 finaliser: a good 64-bit mixer, the basis of every hash here.
uint64_t Mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

double Hash01(int64_t ix, int64_t iy, uint64_t seed) {
  const uint64_t h = Mix64(seed ^ Mix64(static_cast<uint64_t>(ix) * 0x8da6b343ULL ^
                                        static_cast<uint64_t>(iy) * 0xd8163841ULL));
  return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0);
}

// Smooth value noise in [0, 1].
double ValueNoise(double x, double y, uint64_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
  double tx = x - fx, ty = y - fy;
  tx = tx * tx * (3 - 2 * tx);
  ty = ty * ty * (3 - 2 * ty);
  const double a = Hash01(ix, iy, seed), b = Hash01(ix + 1, iy, seed);
  const double c = Hash01(ix, iy + 1, seed), d = Hash01(ix + 1, iy + 1, seed);
  return (a + (b - a) * tx) + ((c + (d - c) * tx) - (a + (b - a) * tx)) * ty;
}

// Fractal noise in [0, 1], `octaves` doublings of frequency.
double Fbm(double x, double y, uint64_t seed, int octaves) {
  double sum = 0, amp = 1, norm = 0;
  for (int o = 0; o < octaves; ++o) {
    sum += amp * ValueNoise(x, y, seed + 7919 * o);
    norm += amp;
    amp *= 0.5;
    x *= 2.03;
    y *= 2.03;
  }
  return sum / norm;
}

using Vec3 = Eigen::Vector3d;
using Colour = Eigen::Vector3d;  // BGR, 0..255 floating

Colour ToColour(const cv::Vec3b& c) { return Colour(c[0], c[1], c[2]); }

Colour Lerp(const Colour& a, const Colour& b, double t) { return a + (b - a) * t; }

bool InRect(double x, double y, double x0, double y0, double x1, double y1) {
  return x >= x0 && x <= x1 && y >= y0 && y <= y1;
}

// Room geometry (world frame): the box the cameras sit in.
constexpr double kRoomXMin = -2.2, kRoomXMax = 2.2;
constexpr double kFloorY = -1.3, kCeilingY = 1.4;
constexpr double kRoomZMin = -0.3, kBackWallZ = 3.6;

Colour Plaster(double u, double v, uint64_t seed, const Colour& base) {
  const double coarse = Fbm(u * 3.0, v * 3.0, seed, 3) - 0.5;
  const double fine = ValueNoise(u * 90.0, v * 90.0, seed + 11) - 0.5;
  return base * (1.0 + 0.12 * coarse + 0.05 * fine);
}

Colour BackWall(double x, double y, uint64_t seed) {
  // Door with a painted frame, wooden panel and a handle.
  const double dx0 = 0.7, dx1 = 1.6, dy1 = 0.75;
  if (InRect(x, y, dx0 - 0.06, kFloorY, dx1 + 0.06, dy1 + 0.06)) {
    if (!InRect(x, y, dx0, kFloorY, dx1, dy1)) return Colour(150, 160, 170);
    if (std::hypot(x - (dx0 + 0.08), y + 0.25) < 0.025) return Colour(40, 45, 50);
    const double grain = Fbm(x * 40.0, y * 1.5, seed + 21, 3);
    Colour wood = Colour(70, 98, 128) * (0.8 + 0.4 * grain);
    // Two inset panels, outlined by a darker groove.
    for (const double py0 : {-1.15, -0.15}) {
      const double px0 = dx0 + 0.1, px1 = dx1 - 0.1, py1 = py0 + 0.8;
      const bool in_outer = InRect(x, y, px0, py0, px1, py1);
      const bool in_inner = InRect(x, y, px0 + 0.015, py0 + 0.015, px1 - 0.015, py1 - 0.015);
      if (in_outer && !in_inner) wood *= 0.7;
    }
    return wood;
  }
  // A framed picture: a muted landscape.
  const double px0 = -1.3, px1 = -0.4, py0 = -0.05, py1 = 0.55;
  if (InRect(x, y, px0, py0, px1, py1)) {
    if (!InRect(x, y, px0 + 0.04, py0 + 0.04, px1 - 0.04, py1 - 0.04)) return Colour(40, 45, 52);
    const double horizon = py0 + 0.25 + 0.12 * Fbm(x * 4.0, 0.0, seed + 31, 3);
    if (y > horizon) {
      const double cloud = Fbm(x * 6.0, y * 10.0, seed + 41, 4);
      return Lerp(Colour(175, 155, 135), Colour(205, 205, 200), std::max(0.0, cloud - 0.45) * 2);
    }
    const double field = Fbm(x * 12.0, y * 12.0, seed + 51, 4);
    return Lerp(Colour(90, 120, 110), Colour(100, 130, 145), field);
  }
  // Light switch.
  if (InRect(x, y, 0.5, -0.05, 0.58, 0.07)) return Colour(215, 220, 222);
  // Skirting board.
  if (y < kFloorY + 0.1) return Colour(195, 200, 205) * (0.95 + 0.05 * ValueNoise(x * 50, y, seed));
  // A shelf with a row of books of muted colours.
  if (InRect(x, y, -2.0, 0.85, -0.9, 0.88)) return Colour(60, 80, 100);
  if (InRect(x, y, -2.0, 0.88, -0.9, 1.14)) {
    const int64_t book = static_cast<int64_t>(std::floor(x / 0.035));
    const double top = 0.88 + 0.18 + 0.07 * Hash01(book, 5, seed);
    if (y < top) {
      const double h = Hash01(book, 9, seed);
      const Colour c = Lerp(Colour(90, 100, 120), Colour(130, 110, 95), h);
      return c * (0.8 + 0.3 * Hash01(book, 13, seed));
    }
  }
  return Plaster(x, y, seed, Colour(172, 186, 198));
}

Colour Floor(double x, double z, uint64_t seed) {
  const double tile = 0.45;
  const double tx = x / tile, tz = z / tile;
  const double fx = tx - std::floor(tx), fz = tz - std::floor(tz);
  const double grout = 0.012 / tile;
  if (fx < grout || fz < grout) return Colour(78, 84, 88);
  const double per_tile =
      Hash01(static_cast<int64_t>(std::floor(tx)), static_cast<int64_t>(std::floor(tz)), seed + 61);
  const double speckle = Fbm(x * 25.0, z * 25.0, seed + 71, 3);
  return Colour(118, 124, 130) * (0.9 + 0.12 * per_tile + 0.15 * (speckle - 0.5));
}

// Colour of the room seen along a ray from origin (world) in direction dir.
Colour RoomColour(const Vec3& o, const Vec3& d, uint64_t seed) {
  double t_exit = 1e30;
  int face = -1;  // 0 x-, 1 x+, 2 floor, 3 ceiling, 4 z-, 5 back wall
  auto consider = [&](double dir, double origin, double lo, double hi, int face_lo) {
    if (dir > 1e-12) {
      const double t = (hi - origin) / dir;
      if (t < t_exit) t_exit = t, face = face_lo + 1;
    } else if (dir < -1e-12) {
      const double t = (lo - origin) / dir;
      if (t < t_exit) t_exit = t, face = face_lo;
    }
  };
  consider(d.x(), o.x(), kRoomXMin, kRoomXMax, 0);
  consider(d.y(), o.y(), kFloorY, kCeilingY, 2);
  consider(d.z(), o.z(), kRoomZMin, kBackWallZ, 4);
  const Vec3 p = o + t_exit * d;
  Colour c;
  switch (face) {
    case 0:
    case 1:
      c = Plaster(p.z(), p.y(), seed + 3, Colour(160, 176, 190));
      if (p.y() < kFloorY + 0.1) c = Colour(195, 200, 205);
      break;
    case 2:
      c = Floor(p.x(), p.z(), seed);
      break;
    case 3:
      c = Plaster(p.x(), p.z(), seed + 5, Colour(214, 220, 224));
      break;
    case 4:
      c = Plaster(p.x(), p.y(), seed + 7, Colour(170, 180, 190));
      break;
    default:
      c = BackWall(p.x(), p.y(), seed);
      break;
  }
  // A ceiling lamp above the viewer: walls darken away from it.
  const Vec3 lamp(0.0, 1.3, 1.6);
  const double dist2 = (p - lamp).squaredNorm();
  return c * (0.62 + 0.38 * std::exp(-dist2 / 6.0));
}

// Ray direction in the camera frame for ideal pixel (u, v), with z = 1.
inline Vec3 RayInCamera(const Eigen::Matrix3d& K, double u, double v) {
  const double y = (v - K(1, 2)) / K(1, 1);
  const double x = (u - K(0, 2) - K(0, 1) * y) / K(0, 0);
  return Vec3(x, y, 1.0);
}

// The same with the divisions done once per camera (the renderer's hot loops).
struct PixelRays {
  explicit PixelRays(const Eigen::Matrix3d& K)
      : fx_inv(1.0 / K(0, 0)), fy_inv(1.0 / K(1, 1)), cx(K(0, 2)), cy(K(1, 2)), skew(K(0, 1)) {}
  Vec3 operator()(double u, double v) const {
    const double y = (v - cy) * fy_inv;
    return Vec3((u - cx - skew * y) * fx_inv, y, 1.0);
  }
  double fx_inv, fy_inv, cx, cy, skew;
};

cv::Mat RenderRoom(const CameraModel& cam, const SyntheticRigOptions& opt) {
  cv::Mat img(cam.height, cam.width, CV_8UC3);
  if (!opt.textured_background) {
    img.setTo(cv::Scalar(opt.flat_background_bgr[0], opt.flat_background_bgr[1],
                         opt.flat_background_bgr[2]));
    return img;
  }
  const Eigen::Isometry3d world_from_camera = ToIsometry(cam.camera_from_world).inverse();
  const Vec3 o = world_from_camera.translation();
  const Eigen::Matrix3d R = world_from_camera.linear();
  constexpr int kSs = 2;
  for (int v = 0; v < cam.height; ++v) {
    auto* row = img.ptr<cv::Vec3b>(v);
    for (int u = 0; u < cam.width; ++u) {
      Colour sum = Colour::Zero();
      for (int sy = 0; sy < kSs; ++sy) {
        for (int sx = 0; sx < kSs; ++sx) {
          const double uu = u + (sx + 0.5) / kSs - 0.5, vv = v + (sy + 0.5) / kSs - 0.5;
          sum += RoomColour(o, R * RayInCamera(cam.K, uu, vv), opt.background_seed);
        }
      }
      sum /= kSs * kSs;
      row[u] = cv::Vec3b(cv::saturate_cast<uint8_t>(sum[0]), cv::saturate_cast<uint8_t>(sum[1]),
                         cv::saturate_cast<uint8_t>(sum[2]));
    }
  }
  return img;
}

// Process-wide cache of rendered rooms: tests and sources build many rigs of
// the same geometry, and the room costs ~50 ms per camera.
cv::Mat CachedRoom(const CameraModel& cam, const SyntheticRigOptions& opt) {
  std::string key;
  auto put = [&key](const void* p, size_t n) { key.append(static_cast<const char*>(p), n); };
  put(&cam.width, sizeof(int));
  put(&cam.height, sizeof(int));
  put(cam.K.data(), sizeof(double) * 9);
  const Eigen::Matrix4d m = ToIsometry(cam.camera_from_world).matrix();
  put(m.data(), sizeof(double) * 16);
  put(&opt.background_seed, sizeof(uint64_t));
  put(&opt.textured_background, sizeof(bool));
  put(&opt.flat_background_bgr, sizeof(cv::Vec3b));
  static std::mutex mu;
  static std::map<std::string, cv::Mat> cache;
  {
    std::lock_guard<std::mutex> lock(mu);
    auto it = cache.find(key);
    if (it != cache.end()) return it->second;
  }
  cv::Mat room = RenderRoom(cam, opt);
  std::lock_guard<std::mutex> lock(mu);
  if (cache.size() >= 16) cache.clear();
  cache.emplace(key, room);
  return room;
}

// ---------------------------------------------------------------------------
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

struct Hit {
  double s = 1e30;  // ray parameter (= depth, the ray has z = 1)
  int kind = 0;     // 0 none, 1 sphere, 2 ellipsoid
  int index = -1;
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

// N(0, 1) samples in Q8 fixed point (value * 256), 2^20 of them, the same in
// every process (Box-Muller over SplitMix64).
const std::vector<int16_t>& UnitNoiseTable() {
  static const std::vector<int16_t> table = [] {
    std::vector<int16_t> t(size_t{1} << 20);
    uint64_t s = 0x5eedULL;
    for (size_t i = 0; i < t.size(); i += 2) {
      const double u1 = static_cast<double>((Mix64(s++) >> 11) + 1) * (1.0 / 9007199254740992.0);
      const double u2 = static_cast<double>(Mix64(s++) >> 11) * (1.0 / 9007199254740992.0);
      const double r = 256.0 * std::sqrt(-2.0 * std::log(u1));
      t[i] = static_cast<int16_t>(
          std::clamp(std::lround(r * std::cos(2 * kPi * u2)), -32767L, 32767L));
      t[i + 1] = static_cast<int16_t>(
          std::clamp(std::lround(r * std::sin(2 * kPi * u2)), -32767L, 32767L));
    }
    return t;
  }();
  return table;
}

// The table above scaled to sigma grey levels in Q4 fixed point (value * 16),
// cached per sigma.
const std::vector<int16_t>& NoiseTableQ4(double sigma) {
  static std::mutex mu;
  static std::map<int64_t, std::unique_ptr<std::vector<int16_t>>> cache;
  const int64_t key = std::llround(sigma * 4096.0);
  std::lock_guard<std::mutex> lock(mu);
  auto& slot = cache[key];
  if (!slot) {
    const std::vector<int16_t>& unit = UnitNoiseTable();
    slot = std::make_unique<std::vector<int16_t>>(unit.size());
    const int64_t k = std::llround(sigma * 256.0);  // Q8 * Q8 >> 12 = Q4
    for (size_t i = 0; i < unit.size(); ++i) {
      (*slot)[i] = static_cast<int16_t>(std::clamp<int64_t>((unit[i] * k) >> 12, -4000, 4000));
    }
  }
  return *slot;
}

struct IllumGains {
  double g[3] = {1, 1, 1};
  bool identity() const { return g[0] == 1 && g[1] == 1 && g[2] == 1; }
};

}  // namespace

// ---------------------------------------------------------------------------

struct SyntheticRig::PropState {
  Eigen::Isometry3d world_from_prop;
};

namespace {

// Everything one camera sees at one instant, built once per (camera, t).
struct CameraScene {
  std::vector<SpherePrim> spheres;
  std::vector<EllipsoidPrim> ellipsoids;
  Vec3 light;  // towards the light, camera frame, unit
};

}  // namespace

Status SyntheticRigOptions::Check() const {
  auto bad = [](const std::string& field, const std::string& why) {
    return InvalidArgument("synthetic." + field + ": " + why);
  };
  if (camera_count < 1) return bad("camera_count", "must be >= 1");
  if (width <= 0) return bad("width", "must be > 0");
  if (height <= 0) return bad("height", "must be > 0");
  if (!(focal_px > 0)) return bad("focal_px", "must be > 0");
  if (camera_centres_in_world.empty() && camera_count > 1 && !(baseline_m > 0))
    return bad("baseline_m", "must be > 0");
  if (!camera_centres_in_world.empty() &&
      static_cast<int>(camera_centres_in_world.size()) != camera_count)
    return bad("camera_centres_in_world", "must list camera_count centres");
  if (!(blur_sigma_px >= 0 && blur_sigma_px <= 10))
    return bad("blur_sigma_px", "must be in [0, 10]");
  if (!(noise_sigma >= 0 && noise_sigma <= 50)) return bad("noise_sigma", "must be in [0, 50]");
  if (marker_supersampling < 1 || marker_supersampling > 16)
    return bad("marker_supersampling", "must be in [1, 16]");
  if (body_supersampling < 1 || body_supersampling > 8)
    return bad("body_supersampling", "must be in [1, 8]");
  if (!(ambient >= 0 && ambient <= 1)) return bad("ambient", "must be in [0, 1]");
  if (!(light_towards_in_world.norm() > 0))
    return bad("light_towards_in_world", "must be non-zero");
  for (int i = 0; i < camera_count; ++i) {
    const Eigen::Vector3d c = camera_centres_in_world.empty()
                                  ? rig_centre_in_world
                                  : camera_centres_in_world[static_cast<size_t>(i)];
    const Eigen::Vector3d dir = look_at_in_world - c;
    if (dir.norm() < 1e-6 || dir.normalized().cross(Eigen::Vector3d::UnitY()).norm() < 1e-6)
      return bad("look_at_in_world",
                 "must differ from the camera centres and not be straight up/down");
  }
  return OkStatus();
}

Status SyntheticScene::Check(int camera_count) const {
  std::set<std::string> prop_names, marker_names;
  int heads = 0;
  for (size_t i = 0; i < props.size(); ++i) {
    const SyntheticProp& p = props[i];
    const std::string where = "scene.props[" + std::to_string(i) + "]";
    if (p.name.empty()) return InvalidArgument(where + ".name: missing");
    if (!prop_names.insert(p.name).second)
      return InvalidArgument(where + ".name: duplicate \"" + p.name + "\"");
    if (!p.world_from_prop) return InvalidArgument(where + ".world_from_prop: missing");
    if (p.is_head && ++heads > 1) return InvalidArgument(where + ".is_head: only one head allowed");
    for (size_t m = 0; m < p.markers.size(); ++m) {
      const SyntheticMarker& mk = p.markers[m];
      const std::string mw = where + ".markers[" + std::to_string(m) + "]";
      if (mk.name.empty()) return InvalidArgument(mw + ".name: missing");
      if (!marker_names.insert(mk.name).second)
        return InvalidArgument(mw + ".name: duplicate \"" + mk.name + "\"");
      if (!(mk.radius_m > 0)) return InvalidArgument(mw + ".radius_m: must be > 0");
    }
    for (size_t b = 0; b < p.bodies.size(); ++b) {
      if (!(p.bodies[b].radii_m.minCoeff() > 0))
        return InvalidArgument(where + ".bodies[" + std::to_string(b) + "].radii_m: must be > 0");
    }
  }
  for (size_t i = 0; i < occluders.size(); ++i) {
    const SyntheticOccluder& o = occluders[i];
    const std::string where = "scene.occluders[" + std::to_string(i) + "]";
    if (o.camera < 0 || o.camera >= camera_count)
      return InvalidArgument(where + ".camera: must be in [0, " + std::to_string(camera_count) +
                             ")");
    if (!(o.t_end_s > o.t_begin_s)) return InvalidArgument(where + ".t_end_s: must be > t_begin_s");
    if (!(o.rect_px.width > 0 && o.rect_px.height > 0))
      return InvalidArgument(where + ".rect_px: must have a positive size");
    if (!o.follow_marker.empty() && !marker_names.count(o.follow_marker))
      return InvalidArgument(where + ".follow_marker: no marker \"" + o.follow_marker + "\"");
  }
  for (size_t i = 0; i < illumination.size(); ++i) {
    const IlluminationChange& c = illumination[i];
    const std::string where = "scene.illumination[" + std::to_string(i) + "]";
    if (!(c.gain > 0)) return InvalidArgument(where + ".gain: must be > 0");
    if (!(c.channel_gain_bgr[0] > 0 && c.channel_gain_bgr[1] > 0 && c.channel_gain_bgr[2] > 0))
      return InvalidArgument(where + ".channel_gain_bgr: must be > 0");
  }
  if (!(ipd_m > 0 && ipd_m < 0.2)) return InvalidArgument("scene.ipd_m: must be in (0, 0.2)");
  return OkStatus();
}

const MarkerTruth* GroundTruth::FindMarker(const std::string& name) const {
  for (const auto& m : markers)
    if (m.name == name) return &m;
  return nullptr;
}

const PropTruth* GroundTruth::FindProp(const std::string& name) const {
  for (const auto& p : props)
    if (p.name == name) return &p;
  return nullptr;
}

Rig MakeSyntheticCameras(const SyntheticRigOptions& o) {
  Rig rig;
  for (int i = 0; i < o.camera_count; ++i) {
    Eigen::Vector3d centre;
    if (!o.camera_centres_in_world.empty()) {
      centre = o.camera_centres_in_world[static_cast<size_t>(i)];
    } else if (o.camera_count == 1) {
      centre = o.rig_centre_in_world;
    } else {
      const double x = -0.5 * o.baseline_m + o.baseline_m * i / (o.camera_count - 1);
      centre = o.rig_centre_in_world + Eigen::Vector3d(x, 0, 0);
    }
    std::string name =
        o.camera_count == 2 ? (i == 0 ? "left" : "right") : "cam" + std::to_string(i);
    rig.cameras.push_back(
        LookAtCamera(std::move(name), o.width, o.height, o.focal_px, centre, o.look_at_in_world));
  }
  return rig;
}

bool SphereOutlineCentre(const CameraModel& camera, const Eigen::Vector3d& centre_in_world,
                         double radius_m, Eigen::Vector2d* pixel) {
  const Vec3 c = camera.camera_from_world * centre_in_world;
  const double D2 = c.squaredNorm(), R2 = radius_m * radius_m;
  if (D2 <= R2 || c.z() * c.z() <= R2) return false;  // inside, or not wholly in front
  // Tangent cone: u^T (c c^T - (D^2 - R^2) I) u = 0 on normalised image
  // coordinates u = (x, y, 1); the ellipse centre solves A2 x = -b.
  const Eigen::Matrix3d A = c * c.transpose() - (D2 - R2) * Eigen::Matrix3d::Identity();
  const Eigen::Vector2d n = -A.topLeftCorner<2, 2>().inverse() * A.block<2, 1>(0, 2);
  const Eigen::Vector3d h = camera.K * Eigen::Vector3d(n.x(), n.y(), 1.0);
  *pixel = h.head<2>() / h.z();
  return true;
}

// ---------------------------------------------------------------------------

SyntheticRig::SyntheticRig(SyntheticRigOptions options, SyntheticScene scene)
    : options_(std::move(options)), scene_(std::move(scene)) {
  const Status st = options_.Check();
  if (!st.ok()) std::fprintf(stderr, "SyntheticRig: %s\n", st.ToString().c_str());
  CVBAR_CHECK(st.ok());
  const Status sc = scene_.Check(options_.camera_count);
  if (!sc.ok()) std::fprintf(stderr, "SyntheticRig: %s\n", sc.ToString().c_str());
  CVBAR_CHECK(sc.ok());
  rig_ = MakeSyntheticCameras(options_);
  for (const auto& cam : rig_.cameras) backgrounds_.push_back(CachedRoom(cam, options_));
  pool_ = std::make_shared<OutputPool>();
  pool_->mats.resize(rig_.cameras.size());
}

Result<SyntheticRig> SyntheticRig::Create(SyntheticRigOptions options, SyntheticScene scene) {
  CVBAR_RETURN_IF_ERROR(options.Check());
  CVBAR_RETURN_IF_ERROR(scene.Check(options.camera_count));
  return SyntheticRig(std::move(options), std::move(scene));
}

std::vector<SyntheticRig::PropState> SyntheticRig::Evaluate(double t_s) const {
  std::vector<PropState> out;
  out.reserve(scene_.props.size());
  for (const auto& p : scene_.props) out.push_back(PropState{p.world_from_prop(t_s)});
  return out;
}

IlluminationChange SyntheticRig::IlluminationAt(double t_s) const {
  IlluminationChange best;
  double best_t = -1e300;
  for (const auto& c : scene_.illumination) {
    if (c.t_from_s <= t_s && c.t_from_s >= best_t) best = c, best_t = c.t_from_s;
  }
  return best;
}

namespace {

template <typename PropStates>
CameraScene BuildCameraScene(const CameraModel& cam, const SyntheticScene& scene,
                             const PropStates& props, const SyntheticRigOptions& opt) {
  CameraScene cs;
  cs.light = (cam.camera_from_world.RotationMatrix() * opt.light_towards_in_world).normalized();
  int marker_index = 0;
  for (size_t i = 0; i < scene.props.size(); ++i) {
    const SyntheticProp& prop = scene.props[i];
    const Eigen::Isometry3d camera_from_prop =
        ToIsometry(cam.camera_from_world) * props[i].world_from_prop;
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

struct OccluderRect {
  double x0, y0, x1, y1;  // continuous pixel coordinates
  Colour colour;
};

// Active occluder cards of one camera, given the markers' projections.
std::vector<OccluderRect> ActiveOccluders(const SyntheticScene& scene, int camera, double t_s,
                                          const std::vector<MarkerTruth>& markers) {
  std::vector<OccluderRect> out;
  for (const auto& o : scene.occluders) {
    if (o.camera != camera || t_s < o.t_begin_s || t_s >= o.t_end_s) continue;
    double cx = o.rect_px.x + 0.5 * o.rect_px.width, cy = o.rect_px.y + 0.5 * o.rect_px.height;
    if (!o.follow_marker.empty()) {
      const MarkerTruth* m = nullptr;
      for (const auto& mk : markers)
        if (mk.name == o.follow_marker) m = &mk;
      if (m == nullptr || !m->views[static_cast<size_t>(camera)].in_front) continue;
      cx = m->views[static_cast<size_t>(camera)].pixel.x();
      cy = m->views[static_cast<size_t>(camera)].pixel.y();
    }
    out.push_back({cx - 0.5 * o.rect_px.width, cy - 0.5 * o.rect_px.height,
                   cx + 0.5 * o.rect_px.width, cy + 0.5 * o.rect_px.height,
                   ToColour(o.colour_bgr)});
  }
  return out;
}

inline uint8_t ToByte(double v) {  // round half up, saturate
  return static_cast<uint8_t>(v <= 0.0 ? 0 : v >= 254.5 ? 255 : static_cast<int>(v + 0.5));
}

}  // namespace

GroundTruth SyntheticRig::Truth(double t_s) const {
  const std::vector<PropState> props = Evaluate(t_s);
  GroundTruth gt;
  gt.t_s = t_s;
  for (size_t i = 0; i < scene_.props.size(); ++i) {
    const SyntheticProp& p = scene_.props[i];
    gt.props.push_back({p.name, props[i].world_from_prop});
    if (p.is_head) {
      gt.has_head = true;
      gt.world_from_head = props[i].world_from_prop;
      gt.left_eye_in_world = gt.world_from_head * Vec3(-0.5 * scene_.ipd_m, 0, 0);
      gt.right_eye_in_world = gt.world_from_head * Vec3(0.5 * scene_.ipd_m, 0, 0);
    }
    for (const auto& m : p.markers) {
      MarkerTruth mt;
      mt.name = m.name;
      mt.prop = p.name;
      mt.centre_in_world = props[i].world_from_prop * m.position_in_prop;
      mt.radius_m = m.radius_m;
      mt.colour_bgr = m.colour_bgr;
      gt.markers.push_back(std::move(mt));
    }
  }
  const size_t n_cam = rig_.cameras.size();
  for (auto& m : gt.markers) m.views.resize(n_cam);
  for (size_t c = 0; c < n_cam; ++c) {
    const CameraModel& cam = rig_.cameras[c];
    const CameraScene cs = BuildCameraScene(cam, scene_, props, options_);
    for (size_t k = 0; k < gt.markers.size(); ++k) {
      MarkerTruth& m = gt.markers[k];
      MarkerView& view = m.views[c];
      const Vec3 pc = cam.camera_from_world * m.centre_in_world;
      view.in_front = pc.z() > 1e-6;
      if (!view.in_front) continue;
      cam.Project(m.centre_in_world, &view.pixel);
      view.in_image = view.pixel.x() >= -0.5 && view.pixel.x() <= cam.width - 0.5 &&
                      view.pixel.y() >= -0.5 && view.pixel.y() <= cam.height - 0.5;
      if (!view.in_image) continue;
      // Line of sight to the sphere's nearest point, against everything else.
      const Vec3 d = pc / pc.z();
      const double s_near = pc.z() * (1.0 - m.radius_m / pc.norm());
      Hit hit;
      for (size_t e = 0; e < cs.ellipsoids.size(); ++e)
        HitEllipsoid(cs.ellipsoids[e], d, static_cast<int>(e), &hit);
      for (size_t s = 0; s < cs.spheres.size(); ++s) {
        if (cs.spheres[s].marker != static_cast<int>(k))
          HitSphere(cs.spheres[s], d, d.squaredNorm(), static_cast<int>(s), &hit);
      }
      view.visible = hit.s >= s_near - 1e-9;
    }
  }
  // Occluder cards (they follow the projections just computed).
  for (size_t c = 0; c < n_cam; ++c) {
    const auto cards = ActiveOccluders(scene_, static_cast<int>(c), t_s, gt.markers);
    for (auto& m : gt.markers) {
      MarkerView& view = m.views[c];
      for (const auto& r : cards) {
        if (InRect(view.pixel.x(), view.pixel.y(), r.x0, r.y0, r.x1, r.y1)) view.visible = false;
      }
    }
  }
  return gt;
}

std::vector<cv::Mat> SyntheticRig::Render(double t_s, uint64_t frame_index) const {
  const std::vector<PropState> props = Evaluate(t_s);
  std::vector<cv::Mat> out;
  for (int c = 0; c < camera_count(); ++c) out.push_back(RenderWith(c, props, t_s, frame_index));
  return out;
}

cv::Mat SyntheticRig::RenderCamera(int camera, double t_s, uint64_t frame_index) const {
  CVBAR_CHECK(camera >= 0 && camera < camera_count());
  return RenderWith(camera, Evaluate(t_s), t_s, frame_index);
}

cv::Mat SyntheticRig::RenderWith(int camera, const std::vector<PropState>& props, double t_s,
                                 uint64_t frame_index) const {
  const CameraModel& cam = rig_.cameras[static_cast<size_t>(camera)];
  const cv::Mat& bg = backgrounds_[static_cast<size_t>(camera)];
  const CameraScene cs = BuildCameraScene(cam, scene_, props, options_);
  const PixelRays ray(cam.K);
  const double ambient = options_.ambient;
  const double ipd = scene_.ipd_m;
  // The passes below draw into a per-thread working image (no allocation per
  // frame); blur and noise then write the pooled output image.
  thread_local cv::Mat scratch;
  bg.copyTo(scratch);
  cv::Mat& img = scratch;

  auto bg_colour = [&bg](int u, int v) {
    const cv::Vec3b p = bg.at<cv::Vec3b>(v, u);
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
    std::vector<int> sph, ell;
    for (const auto& target : cs.spheres) {
      if (target.box.area() == 0) continue;
      sph.clear();
      ell.clear();
      for (size_t s = 0; s < cs.spheres.size(); ++s)
        if ((cs.spheres[s].box & target.box).area() > 0) sph.push_back(static_cast<int>(s));
      for (size_t e = 0; e < cs.ellipsoids.size(); ++e)
        if ((cs.ellipsoids[e].box & target.box).area() > 0) ell.push_back(static_cast<int>(e));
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
    std::vector<MarkerTruth> markers;
    bool need_markers = false;
    for (const auto& o : scene_.occluders)
      if (o.camera == camera && !o.follow_marker.empty() && t_s >= o.t_begin_s && t_s < o.t_end_s)
        need_markers = true;
    if (need_markers) markers = Truth(t_s).markers;
    for (const auto& r : ActiveOccluders(scene_, camera, t_s, markers)) {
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
          const Colour c = under * (1 - a) + r.colour * shade * a;
          row[u] = cv::Vec3b(ToByte(c[0]), ToByte(c[1]), ToByte(c[2]));
        }
      }
    }
  }

  cv::Mat out = AcquireOutput(camera);
  if (options_.blur_sigma_px > 0) {
    cv::GaussianBlur(img, out, cv::Size(0, 0), options_.blur_sigma_px, options_.blur_sigma_px,
                     cv::BORDER_REFLECT_101);
  } else {
    img.copyTo(out);
  }

  // Illumination gains and sensor noise in Q4 fixed point, then rounding.
  const IlluminationChange ill = IlluminationAt(t_s);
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
                                    (static_cast<uint64_t>(camera) + 1) * 0x9e37ULL));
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
  return out;
}

cv::Mat SyntheticRig::AcquireOutput(int camera) const {
  // Reuse an image of this camera that no one holds any more: fresh ~1 MB
  // allocations every frame cost page faults (expensive on some hosts).
  const CameraModel& cam = rig_.cameras[static_cast<size_t>(camera)];
  std::lock_guard<std::mutex> lock(pool_->mu);
  auto& mats = pool_->mats[static_cast<size_t>(camera)];
  for (cv::Mat& m : mats) {
    if (m.u != nullptr && CV_XADD(&m.u->refcount, 0) == 1) return m;  // atomic read
  }
  cv::Mat m(cam.height, cam.width, CV_8UC3);
  if (mats.size() < 6) mats.push_back(m);
  return m;
}

// ---------------------------------------------------------------------------
// Trajectories and scenarios.

namespace {

Eigen::Matrix3d YawPitchRoll(double yaw, double pitch, double roll) {
  return (Eigen::AngleAxisd(yaw, Vec3::UnitY()) * Eigen::AngleAxisd(pitch, Vec3::UnitX()) *
          Eigen::AngleAxisd(roll, Vec3::UnitZ()))
      .toRotationMatrix();
}

constexpr double Deg(double d) { return d * kPi / 180.0; }

}  // namespace

Trajectory StaticTrajectory(const Eigen::Isometry3d& world_from_prop) {
  return [world_from_prop](double) { return world_from_prop; };
}

Trajectory LissajousTrajectory(const LissajousMotion& m) {
  return [m](double t) {
    Vec3 p = m.centre_in_world, a;
    for (int i = 0; i < 3; ++i) {
      p[i] += m.amplitude_m[i] * std::sin(2 * kPi * m.frequency_hz[i] * t + m.phase_rad[i]);
      a[i] = m.angle_amplitude_rad[i] *
             std::sin(2 * kPi * m.angle_frequency_hz[i] * t + m.angle_phase_rad[i]);
    }
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = YawPitchRoll(a[0], a[1], a[2]) * m.base_rotation;
    pose.translation() = p;
    return pose;
  };
}

Trajectory FreezeAfter(Trajectory trajectory, double t_stop_s) {
  return [trajectory = std::move(trajectory), t_stop_s](double t) {
    return trajectory(std::min(t, t_stop_s));
  };
}

SyntheticProp HeadProp(Trajectory world_from_head) {
  SyntheticProp p;
  p.name = "head";
  p.is_head = true;
  p.world_from_prop = std::move(world_from_head);
  p.markers = {{"head.red", {40, 40, 215}, {-0.07, 0.05, -0.02}, 0.015},
               {"head.green", {60, 190, 40}, {0.07, 0.05, -0.02}, 0.015},
               {"head.blue", {210, 90, 30}, {0.0, 0.09, -0.02}, 0.015}};
  SyntheticBody skull;
  skull.style = SyntheticBody::Style::kHead;
  skull.colour_bgr = {125, 155, 210};  // skin
  skull.centre_in_prop = {0.0, 0.015, 0.08};
  skull.radii_m = {0.078, 0.115, 0.100};
  SyntheticBody neck;
  neck.colour_bgr = {115, 145, 200};
  neck.centre_in_prop = {0.0, -0.11, 0.085};
  neck.radii_m = {0.052, 0.07, 0.052};
  p.bodies = {skull, neck};
  return p;
}

SyntheticProp TorsoProp(Trajectory world_from_torso) {
  SyntheticProp p;
  p.name = "torso";
  p.world_from_prop = std::move(world_from_torso);
  SyntheticBody b;
  b.colour_bgr = {120, 100, 88};  // a blue-grey shirt
  b.radii_m = {0.21, 0.22, 0.12};
  p.bodies = {b};
  return p;
}

SyntheticProp WandProp(Trajectory world_from_wand) {
  SyntheticProp p;
  p.name = "wand";
  p.world_from_prop = std::move(world_from_wand);
  p.markers = {{"wand.yellow", {30, 215, 225}, {0, 0, 0}, 0.015}};
  SyntheticBody stick;
  stick.colour_bgr = {50, 50, 52};
  stick.centre_in_prop = {0, -0.125, 0};
  stick.radii_m = {0.007, 0.11, 0.007};
  p.bodies = {stick};
  return p;
}

SyntheticScene DefaultScene() {
  LissajousMotion head;
  head.centre_in_world = {0.0, 0.0, 1.5};
  head.amplitude_m = {0.15, 0.06, 0.10};
  head.frequency_hz = {1 / 7.0, 1 / 4.8, 1 / 11.0};
  head.phase_rad = {0.0, 0.7, 1.3};
  head.angle_amplitude_rad = {Deg(8), Deg(5), Deg(3)};
  head.angle_frequency_hz = {1 / 9.0, 1 / 6.0, 1 / 14.0};
  head.angle_phase_rad = {0.0, 0.4, 1.1};
  const Trajectory head_traj = LissajousTrajectory(head);
  // The torso follows the head's position (not its rotation), below and behind.
  const Trajectory torso_traj = [head_traj](double t) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.translation() = head_traj(t).translation() + Vec3(0.0, -0.36, 0.12);
    return pose;
  };
  LissajousMotion wand;
  wand.centre_in_world = {0.25, -0.2, 1.2};
  wand.amplitude_m = {0.12, 0.10, 0.08};
  wand.frequency_hz = {1 / 3.1, 1 / 4.3, 1 / 5.7};
  wand.phase_rad = {0.5, 0.0, 2.0};
  wand.angle_amplitude_rad = {Deg(10), Deg(10), Deg(20)};
  wand.angle_frequency_hz = {1 / 3.7, 1 / 2.9, 1 / 4.1};
  SyntheticScene s;
  s.name = "default";
  s.props = {HeadProp(head_traj), TorsoProp(torso_traj), WandProp(LissajousTrajectory(wand))};
  return s;
}

SyntheticScene StaticMarkerScene(const Eigen::Vector3d& position_in_world) {
  SyntheticScene s;
  s.name = "static";
  SyntheticProp ball;
  ball.name = "ball";
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.translation() = position_in_world;
  ball.world_from_prop = StaticTrajectory(pose);
  ball.markers = {{"ball.red", {40, 40, 215}, {0, 0, 0}, 0.015}};
  s.props = {ball};
  return s;
}

SyntheticScene BarScene(bool same_colour) {
  LissajousMotion m;
  m.centre_in_world = {0.0, 0.0, 1.5};
  m.amplitude_m = {0.15, 0.10, 0.10};
  m.frequency_hz = {1 / 5.0, 1 / 3.7, 1 / 6.3};
  m.phase_rad = {0.0, 1.0, 0.5};
  m.angle_amplitude_rad = {Deg(35), Deg(10), Deg(25)};
  m.angle_frequency_hz = {1 / 4.1, 1 / 5.3, 1 / 3.3};
  m.angle_phase_rad = {0.3, 0.0, 1.7};
  SyntheticProp bar;
  bar.name = "bar";
  bar.world_from_prop = LissajousTrajectory(m);
  const cv::Vec3b red{40, 40, 215}, green{60, 190, 40};
  bar.markers = {{"bar.a", red, {-0.15, 0, 0}, 0.015},
                 {"bar.b", same_colour ? red : green, {0.15, 0, 0}, 0.015}};
  SyntheticBody rod;
  rod.colour_bgr = {60, 60, 62};
  rod.radii_m = {0.16, 0.006, 0.006};
  bar.bodies = {rod};
  SyntheticScene s;
  s.name = same_colour ? "bar_same" : "bar_different";
  s.props = {bar};
  return s;
}

SyntheticScene LeaveReenterScene() {
  LissajousMotion m;
  m.centre_in_world = {0.0, 0.0, 1.5};
  m.amplitude_m = {1.2, 0.0, 0.0};
  m.frequency_hz = {1 / 8.0, 0, 0};
  SyntheticProp ball;
  ball.name = "ball";
  ball.world_from_prop = LissajousTrajectory(m);
  ball.markers = {{"ball.green", {60, 190, 40}, {0, 0, 0}, 0.015}};
  SyntheticScene s;
  s.name = "leave_reenter";
  s.props = {ball};
  return s;
}

SyntheticScene OcclusionScene(int camera, double t_begin_s, double t_end_s) {
  SyntheticScene s = DefaultScene();
  s.name = "occlusion";
  SyntheticOccluder o;
  o.camera = camera;
  o.t_begin_s = t_begin_s;
  o.t_end_s = t_end_s;
  o.follow_marker = "head.red";
  o.rect_px = cv::Rect2d(0, 0, 40, 40);
  s.occluders = {o};
  return s;
}

SyntheticScene DistractorScene(const Rig& rig, int camera) {
  CVBAR_CHECK(camera >= 0 && camera < static_cast<int>(rig.cameras.size()));
  const CameraModel& cam = rig.cameras[static_cast<size_t>(camera)];
  const Eigen::Isometry3d world_from_camera = ToIsometry(cam.camera_from_world).inverse();
  // Search the view's rim, nearest first, for a point only this camera sees
  // with a margin of 30 px to every other image.
  bool found = false;
  Vec3 best = Vec3::Zero();
  for (double depth = 0.5; depth <= 1.5 && !found; depth += 0.1) {
    for (int step = 0; step < 8 && !found; ++step) {
      const double frac = 0.08 + 0.02 * step;
      for (const Eigen::Vector2d& uv :
           {Eigen::Vector2d(frac * cam.width, 0.5 * cam.height),
            Eigen::Vector2d((1 - frac) * cam.width, 0.5 * cam.height),
            Eigen::Vector2d(0.5 * cam.width, frac * cam.height),
            Eigen::Vector2d(0.5 * cam.width, (1 - frac) * cam.height)}) {
        const Vec3 p = world_from_camera * (depth * RayInCamera(cam.K, uv.x(), uv.y()));
        bool others_see = false;
        for (size_t j = 0; j < rig.cameras.size(); ++j) {
          if (static_cast<int>(j) == camera) continue;
          const CameraModel& other = rig.cameras[j];
          Eigen::Vector2d px;
          if (other.Project(p, &px) && px.x() > -30 && px.x() < other.width + 30 && px.y() > -30 &&
              px.y() < other.height + 30)
            others_see = true;
        }
        if (!others_see) {
          best = p;
          found = true;
          break;
        }
      }
    }
  }
  CVBAR_CHECK(found);  // the rig's views overlap everywhere: no such place
  SyntheticScene s = DefaultScene();
  s.name = "distractor";
  SyntheticProp ball;
  ball.name = "distractor";
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.translation() = best;
  ball.world_from_prop = StaticTrajectory(pose);
  ball.markers = {{"distractor.red", {40, 40, 215}, {0, 0, 0}, 0.015}};
  s.props.push_back(ball);
  return s;
}

SyntheticScene IlluminationScene(double t_gain_s, double gain, double t_cast_s,
                                 cv::Vec3d cast_bgr) {
  SyntheticScene s = DefaultScene();
  s.name = "illumination";
  s.illumination = {{0.0, 1.0, {1, 1, 1}}, {t_gain_s, gain, {1, 1, 1}}};
  if (t_cast_s >= t_gain_s) {
    s.illumination.push_back({t_cast_s, gain, cast_bgr});
  } else {
    s.illumination = {{0.0, 1.0, {1, 1, 1}}, {t_cast_s, 1.0, cast_bgr}, {t_gain_s, gain, cast_bgr}};
  }
  return s;
}

SyntheticScene StopScene(double t_stop_s) {
  LissajousMotion m;
  m.centre_in_world = {0.0, 0.0, 1.5};
  m.amplitude_m = {0.15, 0.10, 0.05};
  m.frequency_hz = {1 / 2.3, 1 / 1.7, 1 / 3.1};
  m.phase_rad = {0.3, 0.0, 0.9};
  SyntheticProp ball;
  ball.name = "ball";
  ball.world_from_prop = FreezeAfter(LissajousTrajectory(m), t_stop_s);
  ball.markers = {{"ball.blue", {210, 90, 30}, {0, 0, 0}, 0.015}};
  SyntheticScene s;
  s.name = "stop";
  s.props = {ball};
  return s;
}

SyntheticScene EmptyScene() {
  SyntheticScene s;
  s.name = "empty";
  return s;
}

std::vector<std::string> SceneNames() {
  return {"default",   "static",     "bar_same",     "bar_different", "leave_reenter",
          "occlusion", "distractor", "illumination", "stop",          "empty"};
}

Result<SyntheticScene> SceneByName(const std::string& name, const Rig& rig) {
  if (name == "default") return DefaultScene();
  if (name == "static") return StaticMarkerScene();
  if (name == "bar_same") return BarScene(true);
  if (name == "bar_different") return BarScene(false);
  if (name == "leave_reenter") return LeaveReenterScene();
  if (name == "occlusion") return OcclusionScene(rig.cameras.size() > 1 ? 1 : 0);
  if (name == "distractor") {
    if (rig.cameras.size() < 2) return InvalidArgument("scenario distractor: needs >= 2 cameras");
    return DistractorScene(rig, 0);
  }
  if (name == "illumination") return IlluminationScene();
  if (name == "stop") return StopScene();
  if (name == "empty") return EmptyScene();
  std::string known;
  for (const auto& n : SceneNames()) known += (known.empty() ? "" : ", ") + n;
  return NotFound("scenario \"" + name + "\": unknown (known: " + known + ")");
}

}  // namespace cvbar
