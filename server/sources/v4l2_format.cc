// V4L2 pixel formats without a device: fourcc names and ChooseFormat(), the
// pick among what a camera offers (v4l2_source.h).
#include <linux/videodev2.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>

#include "server/sources/v4l2_source.h"

namespace cvbar {

uint32_t FourccFromName(const std::string& name) {
  if (name == "YUYV" || name == "YUY2") return V4L2_PIX_FMT_YUYV;
  if (name == "MJPEG" || name == "MJPG") return V4L2_PIX_FMT_MJPEG;
  return 0;
}

std::string FourccName(uint32_t f) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((f >> (8 * i)) & 0xff);
    s[static_cast<size_t>(i)] = (c >= 32 && c < 127) ? c : '?';
  }
  return s;
}

Result<V4l2Format> ChooseFormat(const std::vector<V4l2Format>& offered, const V4l2Format& wanted) {
  auto best_of = [&](uint32_t fourcc) -> std::optional<V4l2Format> {
    std::optional<V4l2Format> best;
    double best_cost = 1e300;
    const double want_area = static_cast<double>(wanted.width) * wanted.height;
    const double want_aspect = static_cast<double>(wanted.width) / std::max(1, wanted.height);
    for (const auto& f : offered) {
      if (f.fourcc != fourcc || f.width <= 0 || f.height <= 0) continue;
      const double area = static_cast<double>(f.width) * f.height;
      const double aspect = static_cast<double>(f.width) / f.height;
      // Size first (log area ratio), then aspect; exact is zero.
      const double cost =
          std::abs(std::log(area / want_area)) * 10 + std::abs(aspect - want_aspect);
      if (cost < best_cost) best_cost = cost, best = f;
    }
    return best;
  };
  const uint32_t other =
      wanted.fourcc == V4L2_PIX_FMT_MJPEG ? V4L2_PIX_FMT_YUYV : V4L2_PIX_FMT_MJPEG;
  if (auto f = best_of(wanted.fourcc)) return *f;
  if (auto f = best_of(other)) return *f;
  std::string list;
  for (const auto& f : offered) {
    list += (list.empty() ? "" : ", ") + FourccName(f.fourcc) + " " + std::to_string(f.width) +
            "x" + std::to_string(f.height);
  }
  return FailedPrecondition("offers neither YUYV nor MJPEG (offers: " +
                            (list.empty() ? std::string("nothing") : list) + ")");
}

}  // namespace cvbar
