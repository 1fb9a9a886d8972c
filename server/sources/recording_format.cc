// The recording format's out-of-line helpers: the "Up" residual filter
// (vectorised), the CRC and the frame size check (recording_format.h).
#include "server/sources/recording_format.h"

#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <opencv2/core/hal/intrin.hpp>

namespace cvbar::recording_format {

namespace {

// dst = a - b (wrap = false: a + b), bytewise mod 256.
void AddOrSubtractRow(const uint8_t* a, const uint8_t* b, size_t n, bool subtract, uint8_t* dst) {
  size_t i = 0;
#if CV_SIMD128
  for (; i + 16 <= n; i += 16) {
    const cv::v_uint8x16 x = cv::v_load(a + i), y = cv::v_load(b + i);
    cv::v_store(dst + i, subtract ? cv::v_sub_wrap(x, y) : cv::v_add_wrap(x, y));
  }
#endif
  for (; i < n; ++i) dst[i] = static_cast<uint8_t>(subtract ? a[i] - b[i] : a[i] + b[i]);
}

}  // namespace

void UpFilter(const uint8_t* src, size_t row_bytes, size_t rows, uint8_t* dst) {
  if (rows == 0) return;
  std::memcpy(dst, src, row_bytes);
  for (size_t v = 1; v < rows; ++v) {
    AddOrSubtractRow(src + v * row_bytes, src + (v - 1) * row_bytes, row_bytes, true,
                     dst + v * row_bytes);
  }
}

void UpUnfilter(const uint8_t* res, size_t row_bytes, size_t rows, uint8_t* dst) {
  if (rows == 0) return;
  std::memcpy(dst, res, row_bytes);
  for (size_t v = 1; v < rows; ++v) {
    AddOrSubtractRow(res + v * row_bytes, dst + (v - 1) * row_bytes, row_bytes, false,
                     dst + v * row_bytes);
  }
}

uint32_t Crc32(const uint8_t* p, size_t n) {
  uLong crc = crc32(0L, Z_NULL, 0);
  // zlib takes uInt lengths; feed large buffers in pieces.
  while (n > 0) {
    const uInt chunk = static_cast<uInt>(std::min<size_t>(n, 1u << 30));
    crc = crc32(crc, p, chunk);
    p += chunk;
    n -= chunk;
  }
  return static_cast<uint32_t>(crc);
}

// Why a w x h frame cannot belong to `camera`, or "" when it can: never larger
// than the header's nominal size (or kMaxSide where the header says 0).
std::string FrameSizeProblem(const RecordingCamera& camera, int w, int h) {
  const int max_w = camera.width > 0 ? camera.width : kMaxSide;
  const int max_h = camera.height > 0 ? camera.height : kMaxSide;
  if (w <= max_w && h <= max_h) return "";
  const std::string size = std::to_string(w) + "x" + std::to_string(h);
  if (camera.width > 0 && camera.height > 0) {
    return size + " frame is larger than the recording's " + std::to_string(camera.width) + "x" +
           std::to_string(camera.height) + " for '" + camera.name + "'";
  }
  return size + " frame is larger than " + std::to_string(kMaxSide) + " pixels a side";
}

}  // namespace cvbar::recording_format
