// The synthetic cameras' sensor noise: tables of Gaussian samples in fixed
// point, the same in every process, so that the synthetic rig's frames are
// deterministic (set k's noise is seeded by k; ray_caster.cc indexes them).
#pragma once

#include <cstdint>
#include <vector>

namespace cvbar {

// N(0, 1) samples in Q8 fixed point (value * 256), 2^20 of them, the same in
// every process (Box-Muller over SplitMix64).
const std::vector<int16_t>& UnitNoiseTable();
// UnitNoiseTable scaled to sigma grey levels in Q4 fixed point (value * 16),
// clamped to +-250 grey levels, cached per sigma (thread-safe).
const std::vector<int16_t>& NoiseTableQ4(double sigma);

}  // namespace cvbar
