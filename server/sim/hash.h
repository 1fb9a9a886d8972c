// Seeded hashing, the simulator's only source of randomness: every texture
// and every noise sample is a pure function of (seed, position), so the same
// options give the same bytes in every process, on every run and thread.
// Internal to server/sim.
#pragma once

#include <cstdint>

namespace cvbar {

// SplitMix64 finaliser: a good 64-bit mixer, the basis of every hash here.
inline uint64_t Mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Uniform in [0, 1) for an integer lattice point (ix, iy) under seed.
inline double Hash01(int64_t ix, int64_t iy, uint64_t seed) {
  const uint64_t h = Mix64(seed ^ Mix64(static_cast<uint64_t>(ix) * 0x8da6b343ULL ^
                                        static_cast<uint64_t>(iy) * 0xd8163841ULL));
  return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0);  // 53 bits / 2^53
}

}  // namespace cvbar
