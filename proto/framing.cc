#include "proto/framing.h"

#include <google/protobuf/stubs/logging.h>

#include <mutex>

#include "server/base/log.h"

namespace cvbar {
namespace {

// libprotobuf reports e.g. invalid UTF-8 in a string field on stderr while
// parsing; with untrusted peers that would let any client flood the log. The
// parse failure itself is reported as a Status, so its chatter goes to
// cvbar's log at debug level (module "net").
void RouteProtobufLogs() {
  static std::once_flag once;
  std::call_once(once, [] {
    google::protobuf::SetLogHandler([](google::protobuf::LogLevel level, const char* file, int line,
                                       const std::string& message) {
      if (level == google::protobuf::LOGLEVEL_FATAL)
        CVBAR_LOG(kError, "net", "protobuf %s:%d: %s", file, line, message.c_str());
      else
        CVBAR_LOG(kDebug, "net", "protobuf %s:%d: %s", file, line, message.c_str());
    });
  });
}

}  // namespace

void AppendVarint(uint64_t value, std::string* out) {
  while (value >= 0x80) {
    out->push_back(static_cast<char>((value & 0x7f) | 0x80));
    value >>= 7;
  }
  out->push_back(static_cast<char>(value));
}

Status AppendFrame(const v1::Message& message, std::string* out, size_t max_frame_bytes) {
  const size_t size = message.ByteSizeLong();
  if (size > max_frame_bytes) {
    return ResourceExhausted("frame of " + std::to_string(size) +
                             " bytes exceeds the maximum frame size of " +
                             std::to_string(max_frame_bytes) + " bytes");
  }
  const size_t start = out->size();
  AppendVarint(size, out);
  const size_t header = out->size() - start;
  out->resize(start + header + size);
  if (!message.SerializeWithCachedSizesToArray(
          reinterpret_cast<uint8_t*>(out->data() + start + header))) {
    out->resize(start);
    return Internal("could not serialise a cvbar.v1.Message of " + std::to_string(size) + " bytes");
  }
  return OkStatus();
}

Result<std::string> EncodeFrame(const v1::Message& message, size_t max_frame_bytes) {
  std::string out;
  CVBAR_RETURN_IF_ERROR(AppendFrame(message, &out, max_frame_bytes));
  return out;
}

Status FrameDecoder::Options::Check() const {
  if (max_frame_bytes == 0 || max_frame_bytes > (size_t{1} << 30)) {
    return InvalidArgument("max_frame_bytes: must be in [1, 2^30], got " +
                           std::to_string(max_frame_bytes));
  }
  return OkStatus();
}

FrameDecoder::FrameDecoder(Options options) : options_(options) {
  CVBAR_CHECK(options_.Check().ok());
  RouteProtobufLogs();
}

void FrameDecoder::Feed(std::string_view bytes) {
  if (!error_.ok() || bytes.empty()) return;
  // Compact lazily: drop consumed bytes once they dominate the buffer.
  if (read_pos_ > 0 && read_pos_ >= buffer_.size() / 2) {
    buffer_.erase(0, read_pos_);
    read_pos_ = 0;
  }
  buffer_.append(bytes.data(), bytes.size());
}

void FrameDecoder::Reset() {
  buffer_.clear();
  read_pos_ = 0;
  error_ = OkStatus();
}

Result<bool> FrameDecoder::Next(v1::Message* message) {
  if (!error_.ok()) return error_;
  const auto* p = reinterpret_cast<const uint8_t*>(buffer_.data()) + read_pos_;
  const size_t avail = buffer_.size() - read_pos_;

  // Length varint.
  uint64_t length = 0;
  size_t header = 0;
  for (;;) {
    if (header == avail) return false;  // varint continues past the buffered bytes
    const uint8_t b = p[header];
    if (header == kMaxVarintBytes - 1) {  // bits 63.. : only 0 or 1 fit, and no continuation
      if (b & 0x80) {
        error_ = InvalidArgument("frame length varint is longer than 10 bytes");
        return error_;
      }
      if (b > 1) {
        error_ = InvalidArgument("frame length varint overflows 64 bits");
        return error_;
      }
    }
    length |= static_cast<uint64_t>(b & 0x7f) << (7 * header);
    ++header;
    if ((b & 0x80) == 0) break;
  }
  if (length > options_.max_frame_bytes) {
    error_ = ResourceExhausted("frame of " + std::to_string(length) +
                               " bytes exceeds the maximum frame size of " +
                               std::to_string(options_.max_frame_bytes) + " bytes");
    return error_;
  }
  if (avail - header < length) return false;

  message->Clear();
  if (!message->ParseFromArray(p + header, static_cast<int>(length))) {
    error_ = InvalidArgument("frame of " + std::to_string(length) +
                             " bytes is not a valid cvbar.v1.Message");
    return error_;
  }
  read_pos_ += header + length;
  if (read_pos_ == buffer_.size()) {
    buffer_.clear();
    read_pos_ = 0;
  }
  return true;
}

}  // namespace cvbar
