// Brick payloads (brick_store.h): the CRC32 of the format, the codecs
// (none, lz4, zstd, png) that encode and decode one (N+2)^3 brick, and the
// per-block value ranges of a decoded brick. The store's file layout, Open's
// checks and the reads are in brick_store.cc.
#include <lz4.h>
#include <zlib.h>
#include <zstd.h>

#include <algorithm>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "client/brick/brick_store.h"

namespace cvbar {

uint32_t BrickCrc32(const void* data, size_t bytes, uint32_t crc_so_far) {
  uLong crc = crc_so_far;
  const auto* p = static_cast<const Bytef*>(data);
  while (bytes > 0) {  // zlib's crc32 takes a uInt length
    const uInt n = uInt(std::min<size_t>(bytes, 1u << 30));
    crc = crc32(crc, p, n);
    p += n;
    bytes -= n;
  }
  return uint32_t(crc);
}

const char* BrickCodecName(BrickCodec codec) {
  switch (codec) {
    case BrickCodec::kNone:
      return "none";
    case BrickCodec::kLz4:
      return "lz4";
    case BrickCodec::kZstd:
      return "zstd";
    case BrickCodec::kPng:
      return "png";
  }
  return "?";
}

Result<BrickCodec> ParseBrickCodec(const std::string& name) {
  for (BrickCodec c : {BrickCodec::kNone, BrickCodec::kLz4, BrickCodec::kZstd, BrickCodec::kPng}) {
    if (name == BrickCodecName(c)) return c;
  }
  return InvalidArgument("'" + name + "' is not a codec (lz4, zstd, png, none)");
}

Status EncodeBrick(BrickCodec codec, const uint8_t* raw, size_t raw_bytes, int edge_with_border,
                   BrickVoxelType type, int zstd_level, std::vector<uint8_t>* out) {
  out->clear();
  switch (codec) {
    case BrickCodec::kNone:
      out->assign(raw, raw + raw_bytes);
      return OkStatus();
    case BrickCodec::kLz4: {
      out->resize(size_t(LZ4_compressBound(int(raw_bytes))));
      const int n = LZ4_compress_default(reinterpret_cast<const char*>(raw),
                                         reinterpret_cast<char*>(out->data()), int(raw_bytes),
                                         int(out->size()));
      if (n <= 0) return Internal("lz4: compression failed");
      out->resize(size_t(n));
      return OkStatus();
    }
    case BrickCodec::kZstd: {
      out->resize(ZSTD_compressBound(raw_bytes));
      const size_t n = ZSTD_compress(out->data(), out->size(), raw, raw_bytes, zstd_level);
      if (ZSTD_isError(n)) return Internal(std::string("zstd: ") + ZSTD_getErrorName(n));
      out->resize(n);
      return OkStatus();
    }
    case BrickCodec::kPng: {
      const int e = edge_with_border;
      const cv::Mat image(e * e, e, type == BrickVoxelType::kU16 ? CV_16UC1 : CV_8UC1,
                          const_cast<uint8_t*>(raw));
      if (!cv::imencode(".png", image, *out)) return Internal("png: encoding failed");
      return OkStatus();
    }
  }
  return InvalidArgument("unknown codec");
}

Status DecodeBrick(BrickCodec codec, const uint8_t* data, size_t bytes, int edge_with_border,
                   BrickVoxelType type, uint8_t* out, size_t raw_bytes) {
  switch (codec) {
    case BrickCodec::kNone:
      if (bytes != raw_bytes) return DataLoss("raw brick of " + std::to_string(bytes) + " bytes");
      std::memcpy(out, data, raw_bytes);
      return OkStatus();
    case BrickCodec::kLz4: {
      const int n = LZ4_decompress_safe(reinterpret_cast<const char*>(data),
                                        reinterpret_cast<char*>(out), int(bytes), int(raw_bytes));
      if (n != int(raw_bytes)) return DataLoss("lz4: corrupt brick");
      return OkStatus();
    }
    case BrickCodec::kZstd: {
      const size_t n = ZSTD_decompress(out, raw_bytes, data, bytes);
      if (ZSTD_isError(n)) return DataLoss(std::string("zstd: ") + ZSTD_getErrorName(n));
      if (n != raw_bytes) return DataLoss("zstd: " + std::to_string(n) + " bytes decoded");
      return OkStatus();
    }
    case BrickCodec::kPng: {
      const int e = edge_with_border;
      const int cv_type = type == BrickVoxelType::kU16 ? CV_16UC1 : CV_8UC1;
      // The image size from the IHDR chunk, checked before the decoder allocates.
      static constexpr uint8_t kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
      auto be32 = [data](size_t at) {
        return uint32_t(data[at]) << 24 | uint32_t(data[at + 1]) << 16 |
               uint32_t(data[at + 2]) << 8 | uint32_t(data[at + 3]);
      };
      if (bytes < 33 || std::memcmp(data, kSignature, 8) != 0 ||
          std::memcmp(data + 12, "IHDR", 4) != 0 || be32(16) != uint32_t(e) ||
          be32(20) != uint32_t(e) * uint32_t(e)) {
        return DataLoss("png: not a " + std::to_string(e) + " x " + std::to_string(e * e) +
                        " image");
      }
      // Grey (colour type 0) of the store's depth: anything else would decode
      // into a larger image than the brick (RGBA 16 bits: 8x), allocated by
      // the decoder.
      const int depth = type == BrickVoxelType::kU16 ? 16 : 8;
      if (data[24] != depth || data[25] != 0) {
        return DataLoss("png: not " + std::to_string(depth) + "-bit grey (bit depth " +
                        std::to_string(data[24]) + ", colour type " + std::to_string(data[25]) +
                        ")");
      }
      // Decoded straight into `out`: a Mat header over the caller's buffer.
      cv::Mat dst(e * e, e, cv_type, out);
      const cv::Mat src(1, int(bytes), CV_8UC1, const_cast<uint8_t*>(data));
      cv::Mat decoded = cv::imdecode(src, cv::IMREAD_UNCHANGED, &dst);
      if (decoded.empty() || decoded.type() != cv_type || decoded.cols != e ||
          decoded.rows != e * e) {
        return DataLoss("png: corrupt brick");
      }
      if (decoded.data != out) decoded.copyTo(dst);
      return OkStatus();
    }
  }
  return DataLoss("unknown codec");
}

void BrickBlockRanges(const uint8_t* voxels, int edge, BrickVoxelType type,
                      std::vector<uint16_t>* out) {
  const int b = BrickBlocksPerAxis(edge), e = edge / b, s = edge + 2;
  const bool wide = type == BrickVoxelType::kU16;
  out->assign(size_t(2) * b * b * b, 0);
  for (int bz = 0; bz < b; ++bz)
    for (int by = 0; by < b; ++by)
      for (int bx = 0; bx < b; ++bx) {
        // Own voxels [b*e, b*e + e) sit at stored [b*e + 1, b*e + e + 1);
        // with the margin, stored [b*e, b*e + e + 1].
        int lo = wide ? 65535 : 255, hi = 0;
        for (int z = bz * e; z <= bz * e + e + 1; ++z)
          for (int y = by * e; y <= by * e + e + 1; ++y) {
            const size_t row = (size_t(z) * s + y) * s;
            for (int x = bx * e; x <= bx * e + e + 1; ++x) {
              const int v =
                  wide ? reinterpret_cast<const uint16_t*>(voxels)[row + x] : voxels[row + x];
              lo = std::min(lo, v);
              hi = std::max(hi, v);
            }
          }
        const size_t i = size_t(bx) + size_t(b) * (by + size_t(b) * bz);
        (*out)[2 * i] = uint16_t(lo);
        (*out)[2 * i + 1] = uint16_t(hi);
      }
}

}  // namespace cvbar
