// Framing of cvbar.v1 messages on a byte stream (TCP).
//
// A frame is a base-128 varint (protobuf style: 7 bits per byte, least
// significant group first, high bit = more bytes follow) holding the payload
// length in bytes, then that many bytes of one serialised cvbar.v1.Message.
// Frames larger than a maximum (default 1 MiB) are refused on both sides: the
// encoder will not produce them and the decoder rejects the length before it
// buffers the payload, so a hostile peer cannot make us allocate.
//
// FrameDecoder is incremental: Feed() whatever bytes arrived, then call Next()
// until it reports that it needs more. An error is sticky: the stream has lost
// sync and the connection must be closed.
//
//   FrameDecoder dec;
//   dec.Feed(buf, n);
//   cvbar::v1::Message msg;
//   for (;;) {
//     Result<bool> got = dec.Next(&msg);
//     if (!got.ok()) { /* send Error, close */ break; }
//     if (!*got) break;  // need more bytes
//     Handle(msg);
//   }
//
// Only the network layers include this header (it includes generated code).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "proto/cvbar.pb.h"
#include "server/base/status.h"

namespace cvbar {

inline constexpr size_t kDefaultMaxFrameBytes = size_t{1} << 20;  // 1 MiB
inline constexpr int kMaxVarintBytes = 10;       // a uint64 needs at most 10 groups of 7 bits
inline constexpr uint32_t kProtocolVersion = 1;  // Hello.protocol_version of this tree

// Appends the varint encoding of `value` (1..10 bytes).
void AppendVarint(uint64_t value, std::string* out);

// Appends one frame (length varint + payload) to *out. RESOURCE_EXHAUSTED
// (and *out unchanged) when the payload would exceed max_frame_bytes.
Status AppendFrame(const v1::Message& message, std::string* out,
                   size_t max_frame_bytes = kDefaultMaxFrameBytes);
// Same, returning a fresh buffer.
Result<std::string> EncodeFrame(const v1::Message& message,
                                size_t max_frame_bytes = kDefaultMaxFrameBytes);

class FrameDecoder {
 public:
  struct Options {
    size_t max_frame_bytes = kDefaultMaxFrameBytes;  // largest payload accepted, bytes
    // INVALID_ARGUMENT naming the field when max_frame_bytes is 0 or above 1 GiB.
    Status Check() const;
  };

  FrameDecoder() : FrameDecoder(Options{}) {}
  // Options must pass Check() (a bad value is a bug: CVBAR_CHECK). The first
  // decoder also routes libprotobuf's own log lines (e.g. "invalid UTF-8" while
  // parsing a hostile frame) to CVBAR_LOG debug, module "net".
  explicit FrameDecoder(Options options);

  // Appends received bytes. Ignored once the decoder is in error.
  void Feed(std::string_view bytes);
  void Feed(const void* data, size_t size) {
    Feed(std::string_view(static_cast<const char*>(data), size));
  }

  // Decodes the next complete frame into *message:
  //   true  -- *message holds the frame;
  //   false -- the buffered bytes end inside a frame, Feed() more;
  //   error -- INVALID_ARGUMENT: length varint longer than 10 bytes or above
  //            2^64, or a payload that is not a cvbar.v1.Message;
  //            RESOURCE_EXHAUSTED: declared length above max_frame_bytes
  //            (reported as soon as the length is read). Sticky.
  Result<bool> Next(v1::Message* message);

  // Bytes fed but not yet consumed by Next().
  size_t buffered_bytes() const { return buffer_.size() - read_pos_; }
  // The sticky error, OK while the stream is in sync.
  const Status& error() const { return error_; }
  // Forgets buffered bytes and any error.
  void Reset();

 private:
  Options options_;
  std::string buffer_;
  size_t read_pos_ = 0;
  Status error_;
};

}  // namespace cvbar
