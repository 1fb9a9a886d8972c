// RecordingReader: checks the header, then reads record by record, trusting
// no size before it is checked against the file and the header (recording.h).
#include <lz4.h>
#include <sys/stat.h>
#include <zstd.h>

#include <cerrno>
#include <cstring>

#include "server/sources/recording.h"
#include "server/sources/recording_format.h"

namespace cvbar {

using namespace recording_format;  // the format both sides share (recording_format.h)

struct RecordingReader::Codecs {
  ZSTD_DCtx* zstd = ZSTD_createDCtx();
  std::vector<uint8_t> residuals;
  ~Codecs() { ZSTD_freeDCtx(zstd); }
};

RecordingReader::RecordingReader(std::string path, std::FILE* file, RecordingHeader header)
    : path_(std::move(path)),
      file_(file),
      header_(std::move(header)),
      codecs_(std::make_unique<Codecs>()) {}

RecordingReader::~RecordingReader() {
  if (file_ != nullptr) std::fclose(file_);
}

Result<std::unique_ptr<RecordingReader>> RecordingReader::Open(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rbe");
  if (f == nullptr) {
    return Status(errno == ENOENT ? StatusCode::kNotFound : StatusCode::kUnavailable,
                  path + ": cannot open recording: " + std::strerror(errno));
  }
  std::setvbuf(f, nullptr, _IOFBF, 1 << 20);
  auto fail = [&](const std::string& why) {
    std::fclose(f);
    return DataLoss(path + ": " + why);
  };
  uint8_t fixed[24];
  if (std::fread(fixed, 1, sizeof(fixed), f) != sizeof(fixed) || std::memcmp(fixed, kMagic, 8) != 0)
    return fail("not a cvbar recording (no CVBREC1 header)");
  if (GetU32(fixed + 8) != kVersion)
    return fail("recording format version " + std::to_string(GetU32(fixed + 8)) + " not supported");
  const uint32_t size = GetU32(fixed + 12);
  if (size < sizeof(fixed) + 4 || size > kMaxHeader) return fail("header size implausible");
  std::vector<uint8_t> h(size);
  std::memcpy(h.data(), fixed, sizeof(fixed));
  if (std::fread(h.data() + sizeof(fixed), 1, size - sizeof(fixed), f) != size - sizeof(fixed))
    return fail("header truncated");
  if (Crc32(h.data(), size - 4) != GetU32(h.data() + size - 4)) return fail("header CRC mismatch");
  RecordingHeader header;
  const uint32_t codec = GetU32(fixed + 16);
  if (codec != 1 && codec != 2) return fail("unknown codec " + std::to_string(codec));
  header.codec = static_cast<RecordingCodec>(codec);
  const uint32_t n = GetU32(fixed + 20);
  Cursor cur(h.data() + sizeof(fixed), size - sizeof(fixed) - 4);
  for (uint32_t i = 0; i < n; ++i) {
    uint32_t w, hh, len;
    const uint8_t* name;
    if (!cur.U32(&w) || !cur.U32(&hh) || !cur.U32(&len) || !cur.Bytes(len, &name))
      return fail("header camera list malformed");
    if (w > kMaxSide || hh > kMaxSide) {
      return fail("header camera " + std::to_string(i) + ": " + std::to_string(w) + "x" +
                  std::to_string(hh) + " is larger than " + std::to_string(kMaxSide) +
                  " pixels a side");
    }
    header.cameras.push_back({std::string(reinterpret_cast<const char*>(name), len),
                              static_cast<int>(w), static_cast<int>(hh)});
  }
  if (!cur.done() || n == 0) return fail("header camera list malformed");
  return std::unique_ptr<RecordingReader>(new RecordingReader(path, f, std::move(header)));
}

Result<FrameSet> RecordingReader::Next() {
  if (!sticky_.ok()) return sticky_;
  auto fail = [this](const std::string& why) {
    sticky_ = DataLoss(path_ + ": frame " + std::to_string(index_) + ": " + why);
    return sticky_;
  };
  uint8_t pre[8];
  const size_t got = std::fread(pre, 1, sizeof(pre), file_);
  if (got == 0 && std::feof(file_)) {
    return OutOfRange(path_ + ": end of recording after " + std::to_string(index_) + " frame sets");
  }
  if (got < sizeof(pre)) return fail("truncated (record header cut short)");
  if (GetU32(pre) != kRecordMarker) return fail("corrupt (no record marker)");
  const uint64_t payload = GetU32(pre + 4);
  if (payload > kMaxPayload) {
    return fail("corrupt (payload size " + std::to_string(payload) + " over " +
                std::to_string(kMaxPayload) + ")");
  }
  // How much of the file is left, before trusting the size with an allocation.
  const long here = std::ftell(file_);  // NOLINT(runtime/int): ftell's type
  struct stat st;
  if (here < 0 || ::fstat(fileno(file_), &st) != 0) return fail("cannot stat file");
  const uint64_t left = static_cast<uint64_t>(st.st_size) - static_cast<uint64_t>(here);
  if (payload + 4 > left) {
    return fail("truncated (record needs " + std::to_string(payload + 4) + " more bytes, " +
                std::to_string(left) + " left)");
  }
  record_.resize(8 + payload + 4);
  std::memcpy(record_.data(), pre, 8);
  if (std::fread(record_.data() + 8, 1, payload + 4, file_) != payload + 4)
    return fail("truncated");
  if (Crc32(record_.data(), 8 + payload) != GetU32(record_.data() + 8 + payload))
    return fail("corrupt (CRC mismatch)");

  Cursor cur(record_.data() + 8, payload);
  FrameSet set;
  uint64_t t, seq;
  uint32_t n;
  if (!cur.U64(&seq) || !cur.U64(&t) || !cur.U32(&n)) return fail("malformed record");
  if (n != header_.cameras.size())
    return fail("has " + std::to_string(n) + " cameras, header " +
                std::to_string(header_.cameras.size()));
  set.seq = seq;
  set.t_capture_ns = static_cast<int64_t>(t);
  for (uint32_t c = 0; c < n; ++c) {
    CameraFrame f;
    uint64_t fseq, ft;
    uint32_t w, h, enc, raw, stored;
    const uint8_t* data;
    if (!cur.U64(&fseq) || !cur.U64(&ft) || !cur.U32(&w) || !cur.U32(&h) || !cur.U32(&enc) ||
        !cur.U32(&raw) || !cur.U32(&stored) || !cur.Bytes(stored, &data))
      return fail("malformed record");
    f.seq = fseq;
    f.t_capture_ns = static_cast<int64_t>(ft);
    if (raw == 0) {
      if (w != 0 || h != 0 || stored != 0) return fail("malformed empty frame");
      set.frames.push_back(std::move(f));
      continue;
    }
    // Every declared size is checked before anything is allocated or
    // decompressed: the CRC only proves the writer meant these bytes.
    const std::string cam = "camera " + std::to_string(c) + ": ";
    if (uint64_t{w} * h * 3 != raw)
      return fail(cam + "size does not match its pixels (" + std::to_string(w) + "x" +
                  std::to_string(h) + " x 3 != " + std::to_string(raw) + " bytes)");
    if (const std::string why =
            FrameSizeProblem(header_.cameras[c], static_cast<int>(w), static_cast<int>(h));
        !why.empty()) {
      return fail(cam + why);
    }
    if (enc == kRaw && stored != raw) {
      return fail(cam + "raw image of " + std::to_string(raw) + " bytes stored in " +
                  std::to_string(stored));
    } else if (enc == kLz4 && uint64_t{raw} > kLz4MaxRatio * uint64_t{stored} + kLz4MaxRatio) {
      return fail(cam + "LZ4 block of " + std::to_string(stored) + " bytes cannot hold " +
                  std::to_string(raw));
    } else if (enc == kZstdUp) {
      const unsigned long long content = ZSTD_getFrameContentSize(data, stored);  // NOLINT
      if (content == ZSTD_CONTENTSIZE_ERROR || content == ZSTD_CONTENTSIZE_UNKNOWN) {
        return fail(cam + "zstd frame has no content size");
      }
      if (content != raw) {
        return fail(cam + "zstd frame declares " + std::to_string(content) + " bytes, the " +
                    std::to_string(w) + "x" + std::to_string(h) + " image needs " +
                    std::to_string(raw));
      }
    } else if (enc != kRaw && enc != kLz4) {
      return fail(cam + "unknown encoding " + std::to_string(enc));
    }
    f.image.create(static_cast<int>(h), static_cast<int>(w), CV_8UC3);
    auto* dst = f.image.ptr<uint8_t>(0);
    bool ok = false;
    if (enc == kRaw) {
      ok = stored == raw;
      if (ok) std::memcpy(dst, data, raw);
    } else if (enc == kLz4) {
      ok = LZ4_decompress_safe(reinterpret_cast<const char*>(data), reinterpret_cast<char*>(dst),
                               static_cast<int>(stored),
                               static_cast<int>(raw)) == static_cast<int>(raw);
    } else if (enc == kZstdUp) {
      codecs_->residuals.resize(raw);
      const size_t r =
          ZSTD_decompressDCtx(codecs_->zstd, codecs_->residuals.data(), raw, data, stored);
      ok = !ZSTD_isError(r) && r == raw;
      if (ok) UpUnfilter(codecs_->residuals.data(), size_t{w} * 3, h, dst);
    }
    if (!ok) return fail("camera " + std::to_string(c) + ": image does not decompress");
    set.frames.push_back(std::move(f));
  }
  if (!cur.done()) return fail("malformed record (trailing bytes)");
  ++index_;
  return set;
}

}  // namespace cvbar
