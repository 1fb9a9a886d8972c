#include "server/sim/room.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <string>

#include "server/sim/hash.h"
#include "server/sim/pixel_rays.h"

namespace cvbar {

namespace {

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

}  // namespace

cv::Mat RenderRoom(const CameraModel& cam, const RoomOptions& opt) {
  cv::Mat img(cam.height, cam.width, CV_8UC3);
  if (!opt.textured) {
    img.setTo(cv::Scalar(opt.flat_bgr[0], opt.flat_bgr[1], opt.flat_bgr[2]));
    return img;
  }
  const Eigen::Isometry3d world_from_camera = cam.camera_from_world.ToIsometry().inverse();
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
          sum += RoomColour(o, R * RayInCamera(cam.K, uu, vv), opt.seed);
        }
      }
      sum /= kSs * kSs;
      row[u] = cv::Vec3b(cv::saturate_cast<uint8_t>(sum[0]), cv::saturate_cast<uint8_t>(sum[1]),
                         cv::saturate_cast<uint8_t>(sum[2]));
    }
  }
  return img;
}

cv::Mat CachedRoom(const CameraModel& cam, const RoomOptions& opt) {
  std::string key;
  auto put = [&key](const void* p, size_t n) { key.append(static_cast<const char*>(p), n); };
  put(&cam.width, sizeof(int));
  put(&cam.height, sizeof(int));
  put(cam.K.data(), sizeof(double) * 9);
  const Eigen::Matrix4d m = cam.camera_from_world.ToIsometry().matrix();
  put(m.data(), sizeof(double) * 16);
  put(&opt.seed, sizeof(uint64_t));
  put(&opt.textured, sizeof(bool));
  put(&opt.flat_bgr, sizeof(cv::Vec3b));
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

}  // namespace cvbar
