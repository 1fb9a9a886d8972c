// Volume files written by hand for the reader tests (tests/volume): a NIfTI-1
// header laid out from nifti1.h's offsets, independent of the loader, voxel
// bytes in either byte order, plain and gzipped files, a known ramp, and the
// message of a failed load.
#pragma once

#include <gtest/gtest.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "client/volume/volume.h"

namespace cvbar::volumetest {

// A NIfTI-1 header laid out by hand (nifti1.h offsets), independent of the loader.
struct Header {
  int16_t ndim = 3;
  int16_t dims[3] = {4, 3, 2};
  int16_t datatype = 4;  // int16
  int16_t bitpix = 16;
  float pixdim[4] = {1, 2, 3, 4};  // qfac, then mm
  float vox_offset = 352;
  float slope = 0, inter = 0;
  uint8_t units = 2;  // mm
  int16_t sform_code = 1;
  float srow[12] = {2, 0, 0, -4, 0, 3, 0, -3, 0, 0, 4, -4};
  bool big_endian = false;
};

template <typename T>
inline void Put(std::vector<uint8_t>& b, size_t off, T v, bool swap) {
  uint8_t bytes[sizeof(T)];
  std::memcpy(bytes, &v, sizeof(T));
  if (swap) std::reverse(bytes, bytes + sizeof(T));
  std::memcpy(&b[off], bytes, sizeof(T));
}

// The header padded to vox_offset (to 352 bytes when vox_offset is not a
// plausible offset: the tests that forge it).
inline std::vector<uint8_t> HeaderBytes(const Header& h) {
  const bool plausible = std::isfinite(h.vox_offset) && h.vox_offset >= 348 && h.vox_offset < 1e6;
  std::vector<uint8_t> b(plausible ? static_cast<size_t>(h.vox_offset) : 352, 0);
  const bool s = h.big_endian;
  Put<int32_t>(b, 0, 348, s);
  Put<int16_t>(b, 40, h.ndim, s);
  for (int i = 0; i < 3; ++i) Put<int16_t>(b, 42 + 2 * i, h.dims[i], s);
  for (int i = 3; i < 7; ++i) Put<int16_t>(b, 42 + 2 * i, 1, s);
  Put<int16_t>(b, 70, h.datatype, s);
  Put<int16_t>(b, 72, h.bitpix, s);
  for (int i = 0; i < 4; ++i) Put<float>(b, 76 + 4 * i, h.pixdim[i], s);
  Put<float>(b, 108, h.vox_offset, s);
  Put<float>(b, 112, h.slope, s);
  Put<float>(b, 116, h.inter, s);
  b[123] = h.units;
  Put<int16_t>(b, 254, h.sform_code, s);
  for (int i = 0; i < 12; ++i) Put<float>(b, 280 + 4 * i, h.srow[i], s);
  std::memcpy(&b[344], "n+1\0", 4);
  return b;
}

template <typename T>
inline std::vector<uint8_t> VoxelBytes(const std::vector<T>& v, bool big_endian) {
  std::vector<uint8_t> b(v.size() * sizeof(T));
  for (size_t i = 0; i < v.size(); ++i) Put<T>(b, i * sizeof(T), v[i], big_endian);
  return b;
}

inline void WritePlain(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()), bytes.size());
}

inline void WriteGz(const std::string& path, const std::vector<uint8_t>& bytes) {
  gzFile f = gzopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(gzwrite(f, bytes.data(), bytes.size()), int(bytes.size()));
  gzclose(f);
}

inline std::vector<uint8_t> Concat(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
  std::vector<uint8_t> out(a.size() + b.size());
  std::copy(a.begin(), a.end(), out.begin());
  std::copy(b.begin(), b.end(), out.begin() + static_cast<std::ptrdiff_t>(a.size()));
  return out;
}

// Values 0..23 (i fastest) times 10, minus 50: a known linear ramp.
inline std::vector<int16_t> Ramp() {
  std::vector<int16_t> v(24);
  for (int i = 0; i < 24; ++i) v[i] = static_cast<int16_t>(10 * i - 50);
  return v;
}

inline void ExpectRampNormalised(const Volume& v) {
  ASSERT_EQ(v.voxels.size(), 24u);
  for (int n = 0; n < 24; ++n) {
    // min..max of the ramp maps to 0..255 linearly.
    EXPECT_EQ(v.voxels[n], static_cast<uint8_t>(std::lround(n * 255.0 / 23.0))) << "voxel " << n;
  }
}

// when it loaded.
inline std::string FailureOf(const Result<Volume>& r, StatusCode code) {
  EXPECT_FALSE(r.ok());
  if (r.ok()) return "";
  EXPECT_EQ(r.status().code(), code) << r.status().ToString();
  EXPECT_EQ(r.status().message().find('\n'), std::string::npos) << "one line";
  return r.status().message();
}

}  // namespace cvbar::volumetest
