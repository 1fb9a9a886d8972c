#include "server/sources/recording.h"

#include <fcntl.h>
#include <lz4.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>
#include <zstd.h>

#include <cerrno>
#include <cstring>
#include <opencv2/core/hal/intrin.hpp>

#include "server/base/clock.h"
#include "server/base/log.h"

namespace cvbar {

namespace {

constexpr char kMagic[8] = {'C', 'V', 'B', 'R', 'E', 'C', '1', '\0'};
constexpr uint32_t kVersion = 1;
constexpr uint32_t kRecordMarker = 0x46425643;  // "CVBF" little-endian
constexpr size_t kMaxHeader = 1 << 20;
constexpr uint64_t kMaxPayload = uint64_t{1} << 31;
constexpr size_t kQueueLimit = 16;
// Largest image side a recording may hold (a camera whose nominal size the
// header does not know, or the nominal size itself): 16384 x 16384 x 3 bytes
// is the most one frame can make the reader allocate.
constexpr int kMaxSide = 16384;
// LZ4 inflates a block by at most 255:1 (a match costs >= 1 byte per 255).
constexpr uint64_t kLz4MaxRatio = 255;

// Per-frame encodings. kZstdUp is zstd over the residuals of the PNG "Up"
// predictor (residual = pixel - the pixel a row above, mod 256): sensor noise
// leaves little for LZ77 to find, but the residuals are small numbers that
// zstd's entropy stage packs well (about 2:1 on the synthetic rig's images,
// against 1.3:1 for zstd alone and 1.0:1 for LZ4). "Up" rather than
// "Average" (5 % smaller files) because both directions vectorise.
enum Encoding : uint32_t { kRaw = 0, kLz4 = 1, kZstdUp = 2 };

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

void PutU32(std::vector<uint8_t>* b, uint32_t v) {
  for (int i = 0; i < 4; ++i) b->push_back(static_cast<uint8_t>(v >> (8 * i)));
}
void PutU64(std::vector<uint8_t>* b, uint64_t v) {
  for (int i = 0; i < 8; ++i) b->push_back(static_cast<uint8_t>(v >> (8 * i)));
}
void PatchU32(std::vector<uint8_t>* b, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i)
    (*b)[at + static_cast<size_t>(i)] = static_cast<uint8_t>(v >> (8 * i));
}
uint32_t GetU32(const uint8_t* p) {
  return uint32_t{p[0]} | uint32_t{p[1]} << 8 | uint32_t{p[2]} << 16 | uint32_t{p[3]} << 24;
}
uint64_t GetU64(const uint8_t* p) { return uint64_t{GetU32(p)} | uint64_t{GetU32(p + 4)} << 32; }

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

Status WriteAll(int fd, const uint8_t* p, size_t n, const std::string& path) {
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      const StatusCode code =
          errno == ENOSPC ? StatusCode::kResourceExhausted : StatusCode::kUnavailable;
      return Status(code, path + ": write: " + std::strerror(errno));
    }
    p += w;
    n -= static_cast<size_t>(w);
  }
  return OkStatus();
}

// Bounds-checked little-endian reader over one record's payload.
class Cursor {
 public:
  Cursor(const uint8_t* p, size_t n) : p_(p), end_(p + n) {}
  bool U32(uint32_t* v) {
    if (end_ - p_ < 4) return false;
    *v = GetU32(p_);
    p_ += 4;
    return true;
  }
  bool U64(uint64_t* v) {
    if (end_ - p_ < 8) return false;
    *v = GetU64(p_);
    p_ += 8;
    return true;
  }
  bool Bytes(size_t n, const uint8_t** out) {
    if (static_cast<size_t>(end_ - p_) < n) return false;
    *out = p_;
    p_ += n;
    return true;
  }
  bool done() const { return p_ == end_; }

 private:
  const uint8_t* p_;
  const uint8_t* end_;
};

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

}  // namespace

RecordingHeader HeaderFor(const FrameSet& set, const std::vector<std::string>& names,
                          RecordingCodec codec) {
  RecordingHeader h;
  h.codec = codec;
  for (size_t i = 0; i < set.frames.size(); ++i) {
    RecordingCamera c;
    c.name = i < names.size() ? names[i] : "cam" + std::to_string(i);
    c.width = set.frames[i].image.cols;
    c.height = set.frames[i].image.rows;
    h.cameras.push_back(c);
  }
  return h;
}

// ---------------------------------------------------------------------------

struct RecordingWriter::Codecs {
  ZSTD_CCtx* zstd = nullptr;
  std::vector<uint8_t> residuals;
  ~Codecs() {
    if (zstd != nullptr) ZSTD_freeCCtx(zstd);
  }
};

RecordingWriter::RecordingWriter(std::string path, int fd, RecordingHeader header, Options options)
    : path_(std::move(path)),
      fd_(fd),
      header_(std::move(header)),
      options_(options),
      codecs_(std::make_unique<Codecs>()) {
  if (header_.codec == RecordingCodec::kZstd) codecs_->zstd = ZSTD_createCCtx();
}

Result<std::unique_ptr<RecordingWriter>> RecordingWriter::Create(const std::string& path,
                                                                 RecordingHeader header,
                                                                 Options options) {
  if (header.cameras.empty())
    return InvalidArgument(path + ": recording needs at least one camera");
  if (header.codec != RecordingCodec::kLz4 && header.codec != RecordingCodec::kZstd)
    return InvalidArgument(path + ": unknown codec");
  if (options.zstd_level < 1 || options.zstd_level > 19)
    return InvalidArgument("recording.zstd_level: must be in [1, 19]");
  if (options.lz4_acceleration < 1)
    return InvalidArgument("recording.lz4_acceleration: must be >= 1");
  std::vector<uint8_t> h(kMagic, kMagic + 8);
  PutU32(&h, kVersion);
  PutU32(&h, 0);  // size, patched below
  PutU32(&h, static_cast<uint32_t>(header.codec));
  PutU32(&h, static_cast<uint32_t>(header.cameras.size()));
  for (const auto& c : header.cameras) {
    PutU32(&h, static_cast<uint32_t>(c.width));
    PutU32(&h, static_cast<uint32_t>(c.height));
    PutU32(&h, static_cast<uint32_t>(c.name.size()));
    h.insert(h.end(), c.name.begin(), c.name.end());
  }
  PatchU32(&h, 12, static_cast<uint32_t>(h.size() + 4));
  PutU32(&h, Crc32(h.data(), h.size()));
  if (h.size() > kMaxHeader) return InvalidArgument(path + ": header too large (camera names?)");
  for (size_t i = 0; i < header.cameras.size(); ++i) {
    const RecordingCamera& c = header.cameras[i];
    if (c.width < 0 || c.height < 0 || c.width > kMaxSide || c.height > kMaxSide) {
      return InvalidArgument(path + ": camera " + std::to_string(i) + ": nominal size " +
                             std::to_string(c.width) + "x" + std::to_string(c.height) +
                             " is not in [0, " + std::to_string(kMaxSide) + "]");
    }
  }

  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Unavailable(path + ": cannot create recording: " + std::strerror(errno));
  Status st = WriteAll(fd, h.data(), h.size(), path);
  if (!st.ok()) {
    ::close(fd);
    return st;
  }
  auto w =
      std::unique_ptr<RecordingWriter>(new RecordingWriter(path, fd, std::move(header), options));
  w->bytes_ = h.size();
  return w;
}

RecordingWriter::~RecordingWriter() {
  const Status st = Close();
  if (!st.ok()) CVBAR_LOG(kError, "sources", "%s", st.ToString().c_str());
}

Status RecordingWriter::Append(const FrameSet& set) {
  if (fd_ < 0) return FailedPrecondition(path_ + ": recording is closed");
  if (set.frames.size() != header_.cameras.size()) {
    return InvalidArgument(path_ + ": set has " + std::to_string(set.frames.size()) +
                           " cameras, the recording " + std::to_string(header_.cameras.size()));
  }
  std::vector<uint8_t>& r = record_;
  r.clear();
  PutU32(&r, kRecordMarker);
  PutU32(&r, 0);  // payload size, patched below
  PutU64(&r, set.seq);
  PutU64(&r, static_cast<uint64_t>(set.t_capture_ns));
  PutU32(&r, static_cast<uint32_t>(set.frames.size()));
  for (size_t i = 0; i < set.frames.size(); ++i) {
    const CameraFrame& f = set.frames[i];
    PutU64(&r, f.seq);
    PutU64(&r, static_cast<uint64_t>(f.t_capture_ns));
    if (!f.ok()) {
      for (int k = 0; k < 5; ++k) PutU32(&r, 0);
      continue;
    }
    if (f.image.type() != CV_8UC3) {
      return InvalidArgument(path_ + ": camera " + std::to_string(i) + ": image is not CV_8UC3");
    }
    // What the reader would refuse is not written.
    if (const std::string why = FrameSizeProblem(header_.cameras[i], f.image.cols, f.image.rows);
        !why.empty()) {
      return InvalidArgument(path_ + ": camera " + std::to_string(i) + ": " + why);
    }
    const cv::Mat img = f.image.isContinuous() ? f.image : f.image.clone();
    const size_t raw = img.total() * 3;
    if (raw > kMaxPayload / 2) return InvalidArgument(path_ + ": image too large");
    PutU32(&r, static_cast<uint32_t>(img.cols));
    PutU32(&r, static_cast<uint32_t>(img.rows));
    const size_t enc_at = r.size();
    PutU32(&r, kRaw);
    PutU32(&r, static_cast<uint32_t>(raw));
    const size_t stored_at = r.size();
    PutU32(&r, 0);
    const size_t data_at = r.size();
    const auto* src = img.ptr<uint8_t>(0);
    size_t stored = 0;
    uint32_t encoding = kRaw;
    if (header_.codec == RecordingCodec::kLz4) {
      const int bound = LZ4_compressBound(static_cast<int>(raw));
      r.resize(data_at + static_cast<size_t>(bound));
      const int n = LZ4_compress_fast(reinterpret_cast<const char*>(src),
                                      reinterpret_cast<char*>(r.data() + data_at),
                                      static_cast<int>(raw), bound, options_.lz4_acceleration);
      if (n > 0 && static_cast<size_t>(n) < raw) stored = static_cast<size_t>(n), encoding = kLz4;
    } else {
      codecs_->residuals.resize(raw);
      UpFilter(src, static_cast<size_t>(img.cols) * 3, static_cast<size_t>(img.rows),
               codecs_->residuals.data());
      const size_t bound = ZSTD_compressBound(raw);
      r.resize(data_at + bound);
      const size_t n = ZSTD_compressCCtx(codecs_->zstd, r.data() + data_at, bound,
                                         codecs_->residuals.data(), raw, options_.zstd_level);
      if (!ZSTD_isError(n) && n < raw) stored = n, encoding = kZstdUp;
    }
    if (encoding == kRaw) {  // incompressible: keep the bytes as they are
      r.resize(data_at + raw);
      std::memcpy(r.data() + data_at, src, raw);
      stored = raw;
    }
    r.resize(data_at + stored);
    PatchU32(&r, enc_at, encoding);
    PatchU32(&r, stored_at, static_cast<uint32_t>(stored));
  }
  if (r.size() - 8 > kMaxPayload) return InvalidArgument(path_ + ": frame set too large");
  PatchU32(&r, 4, static_cast<uint32_t>(r.size() - 8));
  PutU32(&r, Crc32(r.data(), r.size()));
  CVBAR_RETURN_IF_ERROR(WriteAll(fd_, r.data(), r.size(), path_));
  ++sets_;
  bytes_ += r.size();
  if (options_.fsync_every > 0 && sets_ % static_cast<uint64_t>(options_.fsync_every) == 0 &&
      ::fsync(fd_) != 0) {
    return Unavailable(path_ + ": fsync: " + std::strerror(errno));
  }
  return OkStatus();
}

Status RecordingWriter::Close() {
  if (fd_ < 0) return OkStatus();
  Status st;
  if (::fsync(fd_) != 0) st = Unavailable(path_ + ": fsync: " + std::strerror(errno));
  if (::close(fd_) != 0 && st.ok()) st = Unavailable(path_ + ": close: " + std::strerror(errno));
  fd_ = -1;
  return st;
}

// ---------------------------------------------------------------------------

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

// ---------------------------------------------------------------------------

RecordingSource::RecordingSource(Options options) : options_(std::move(options)) {}

std::string RecordingSource::Describe() const {
  return "recording(" + options_.path + (options_.realtime ? ", real-time" : "") + ")";
}

int RecordingSource::camera_count() const {
  return reader_ ? static_cast<int>(reader_->header().cameras.size()) : 0;
}

Status RecordingSource::Start() {
  if (reader_) return FailedPrecondition("recording: already started");
  if (options_.path.empty()) return InvalidArgument("source.recording.path: missing");
  CVBAR_ASSIGN_OR_RETURN(reader_, RecordingReader::Open(options_.path));
  std::vector<std::string> names;
  for (const auto& c : reader_->header().cameras) names.push_back(c.name);
  board_ = std::make_unique<StatusBoard>(names);
  for (int c = 0; c < board_->size(); ++c) board_->SetConnected(c, true);
  start_ns_ = MonotonicNowNs();
  return OkStatus();
}

std::vector<CameraStatus> RecordingSource::camera_status() const {
  return board_ ? board_->Snapshot() : std::vector<CameraStatus>{};
}

Result<FrameSet> RecordingSource::Next() {
  if (!reader_) return FailedPrecondition("recording: Next() before Start()");
  if (stop_.stopped()) return Status(StatusCode::kCancelled, "recording: stopped");
  Result<FrameSet> set = reader_->Next();
  if (!set.ok()) {
    if (set.status().code() == StatusCode::kDataLoss) {
      for (int c = 0; c < board_->size(); ++c) board_->SetError(c, set.status().message());
    }
    return set;
  }
  if (first_) first_t_ns_ = set->t_capture_ns, first_ = false;
  if (options_.realtime && !stop_.SleepUntil(start_ns_ + (set->t_capture_ns - first_t_ns_)))
    return Status(StatusCode::kCancelled, "recording: stopped");
  const int64_t now = MonotonicNowNs();
  for (size_t c = 0; c < set->frames.size(); ++c) {
    if (set->frames[c].ok()) {
      board_->Delivered(static_cast<int>(c), now);
    } else {
      board_->Dropped(static_cast<int>(c));
    }
  }
  return set;
}

// ---------------------------------------------------------------------------

RecordingTap::RecordingTap(std::unique_ptr<FrameSource> inner) : inner_(std::move(inner)) {
  CVBAR_CHECK(inner_ != nullptr);
}

RecordingTap::~RecordingTap() { Stop(); }

Status RecordingTap::StartRecording(const std::string& path, RecordingCodec codec) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (active_ || thread_.joinable()) return FailedPrecondition(path + ": already recording");
  }
  // Fail now, not at the next set, when the file cannot be created.
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Unavailable(path + ": cannot create recording: " + std::strerror(errno));
  ::close(fd);
  std::lock_guard<std::mutex> lock(mu_);
  pending_path_ = path;
  pending_codec_ = codec;
  writer_.reset();
  queue_.clear();
  write_error_ = OkStatus();
  dropped_ = 0;
  closing_ = false;
  active_ = true;
  thread_ = std::thread(&RecordingTap::WriterLoop, this);
  return OkStatus();
}

void RecordingTap::WriterLoop() {
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    cv_.wait(lock, [this] { return !queue_.empty() || closing_; });
    if (queue_.empty()) break;  // closing and drained
    FrameSet set = std::move(queue_.front());
    queue_.pop_front();
    lock.unlock();
    Status st;
    if (!writer_) {
      std::vector<std::string> names;
      for (const auto& s : inner_->camera_status()) names.push_back(s.name);
      Result<std::unique_ptr<RecordingWriter>> w =
          RecordingWriter::Create(pending_path_, HeaderFor(set, names, pending_codec_));
      if (w.ok()) {
        writer_ = std::move(w).value();
      } else {
        st = w.status();
      }
    }
    if (st.ok()) st = writer_->Append(set);
    lock.lock();
    if (!st.ok()) {
      CVBAR_LOG(kError, "sources", "recording stopped: %s", st.ToString().c_str());
      write_error_ = st;
      active_ = false;
      queue_.clear();
      break;
    }
  }
}

Result<FrameSet> RecordingTap::Next() {
  Result<FrameSet> set = inner_->Next();
  if (set.ok()) {
    std::lock_guard<std::mutex> lock(mu_);
    if (active_) {
      if (queue_.size() < kQueueLimit) {
        queue_.push_back(*set);  // shares the images, no pixel copy
        cv_.notify_all();
      } else {
        ++dropped_;
      }
    }
  }
  return set;
}

Status RecordingTap::StopRecording() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    active_ = false;
    closing_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  std::lock_guard<std::mutex> lock(mu_);
  Status st = write_error_;
  if (writer_) {
    const Status c = writer_->Close();
    if (st.ok()) st = c;
    writer_.reset();
  }
  if (dropped_ > 0)
    CVBAR_LOG(kWarn, "sources", "recording left out %llu sets (disk too slow)",
              static_cast<unsigned long long>(dropped_));  // NOLINT(runtime/int)
  return st;
}

bool RecordingTap::recording() const {
  std::lock_guard<std::mutex> lock(mu_);
  return active_;
}

uint64_t RecordingTap::recording_dropped() const {
  std::lock_guard<std::mutex> lock(mu_);
  return dropped_;
}

void RecordingTap::Stop() {
  inner_->Stop();
  const Status st = StopRecording();
  if (!st.ok()) CVBAR_LOG(kError, "sources", "%s", st.ToString().c_str());
}

}  // namespace cvbar
