// RecordingWriter: the file header, then one CRC-checked record per frame
// set, each encoded in memory and written with one write(2) (recording.h).
// Also HeaderFor, the header that describes a set's cameras.
#include <fcntl.h>
#include <lz4.h>
#include <unistd.h>
#include <zstd.h>

#include <cerrno>
#include <cstring>

#include "server/base/log.h"
#include "server/sources/recording.h"
#include "server/sources/recording_format.h"

namespace cvbar {

using namespace recording_format;  // the format both sides share (recording_format.h)

namespace {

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
}  // namespace cvbar
