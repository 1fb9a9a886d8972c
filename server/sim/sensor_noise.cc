// The sensor noise tables of the synthetic cameras (sensor_noise.h).
#include "server/sim/sensor_noise.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <numbers>

#include "server/sim/hash.h"

namespace cvbar {

namespace {
constexpr double kPi = std::numbers::pi;
}  // namespace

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

}  // namespace cvbar
