// ShmSink: rendered frames in POSIX shared memory, for a projector display
// process on the same machine (no copy through a pipe, no blocking: the
// renderer never waits for the display, the display always takes the
// newest whole frame).
//
// `--sink shm --out NAME` creates the object /NAME (Linux: /dev/shm/NAME)
// when the sink is created (empty, so a name conflict is reported before the
// volume is read), sizes it at the first frame for that frame's viewports,
// and unlinks it when the sink is destroyed (cvbar-render turns SIGINT,
// SIGTERM and SIGHUP into a normal stop, so they remove it too; only a crash
// or SIGKILL leaves it behind). Layout, little-endian, offsets in bytes:
//   0    char[4]  magic "CVSM" (stored last: zero while the object is set up)
//   4    uint32   version (1)
//   8    uint32   header bytes (the slots start here, 4 KiB aligned)
//   12   uint32   slot count (3: one being written, one being read, one spare)
//   16   uint32   viewport count V (<= 16)
//   20   uint32   slot bytes (64-byte slot header + every viewport's pixels)
//   24   uint64   latest: the slot index of the newest whole frame + 1 (0: none yet)
//   64   V x {uint32 width, height, stride bytes, offset of its pixels in a slot}
// Slot s at header_bytes + s * slot_bytes:
//   0    uint64   sequence: odd while the renderer writes the slot, even when whole
//   8    uint64   frame index
//   64.. the viewports' RGBA8 rows, row 0 at the top, at their offsets
// A reader loads `latest`, then the slot's sequence, copies the pixels and
// loads the sequence again: equal and even means the copy is whole
// (a seqlock; ShmFrameReader does this). Viewports keep their sizes for the
// whole run; a frame whose viewports differ from the first frame's is an error.
//
// Who may use a name. The object is created exclusively (O_EXCL) with mode
// 0600 (set with fchmod, whatever the umask), so only the renderer's user
// reads the frames: the display process runs as that user. The sink holds an
// exclusive flock() on it for its whole life. When /NAME already exists:
//   - owned by another user, or with any group/other permission bit: refused
//     (kPermissionDenied naming it and its owner or mode); it is left as is;
//   - ours and 0600 but locked (another live renderer writes it), or not a
//     frame buffer (no "CVSM" magic): refused (kAlreadyExists);
//   - ours, 0600, a frame buffer and unlocked (a renderer that crashed or was
//     killed left it): unlinked and created afresh.
// An existing object is never reused in place. The first frame reserves the
// object's whole size in tmpfs (posix_fallocate): a /dev/shm too small is
// kResourceExhausted at that frame ("cannot reserve 942 KiB for 3 frames: No
// space left on device, 256 KiB free"), never a SIGBUS on a later write.
//
// The reader trusts nothing in the object: every size, offset and index it
// uses (slot count, header and slot bytes, viewport count, width, height,
// stride, offset, latest) is loaded once and checked against the mapped size
// on every ReadLatest(), since a writer may change them after Open(). A
// writer that shrinks the object after Open() is seen (kDataLoss) at the next
// read; one that shrinks it during a copy can still fault the reader (a
// mapping outlives its file's size). ShmSink never resizes.
//
//   Result<std::unique_ptr<ShmSink>> sink = ShmSink::Create("cvbar-left-wall");
//   Result<std::unique_ptr<ShmFrameReader>> r = ShmFrameReader::Open("cvbar-left-wall");
//   Result<ShmFrame> f = (*r)->ReadLatest();  // kUnavailable until a frame is whole
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "client/render/output_sink.h"
#include "server/base/status.h"

namespace cvbar {

class ShmSink : public OutputSink {
 public:
  static constexpr int kSlots = 3;
  static constexpr int kMaxViewports = 16;
  static constexpr int kMaxSide = 65536;  // pixels, a viewport's width or height
  // Checks the name (1..200 characters of [A-Za-z0-9._-]) and creates the
  // empty object /NAME by the rule above. kInvalidArgument naming the name;
  // kPermissionDenied / kAlreadyExists for a name that exists and is not a
  // stale object of ours; kUnavailable with the system's reason otherwise.
  static Result<std::unique_ptr<ShmSink>> Create(const std::string& name);
  ~ShmSink() override;  // unmaps, unlinks /NAME (if it is still this object), closes
  ShmSink(const ShmSink&) = delete;
  ShmSink& operator=(const ShmSink&) = delete;
  // The first frame's viewports are staged and the object is sized at its
  // EndFrame(); later frames are written in place. kInvalidArgument for a
  // viewport out of range or whose size differs from the first frame's.
  Status Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) override;
  // Publishes the frame's slot as the newest whole frame. At the first frame:
  // kInvalidArgument for more than 16 viewports or one of 0 or more than
  // kMaxSide pixels a side; kResourceExhausted when /dev/shm cannot hold it.
  Status EndFrame(const StereoFrame& frame) override;

 private:
  ShmSink(std::string name, int fd) : name_(std::move(name)), fd_(fd) {}
  // Sizes, reserves and maps the object for viewports of these sizes (width, height).
  Status Map(const std::vector<std::array<int, 2>>& sizes);
  // Copies one viewport into the slot being written (marking it odd first).
  void Write(int viewport, const RgbaImageView& image);
  uint8_t* CurrentSlot() const;  // the slot this frame is written to
  std::string name_;
  int fd_ = -1;  // the object, flock()ed (LOCK_EX) while the sink lives
  // The first frame is staged (its viewports' sizes are known at its end).
  std::vector<std::vector<uint8_t>> staged_;
  std::vector<std::array<int, 2>> staged_sizes_;
  uint8_t* base_ = nullptr;
  size_t bytes_ = 0;
  // The layout as written, kept here: the sink never reads it back from the
  // shared object (another process of the same user could change it).
  size_t header_bytes_ = 0, slot_bytes_ = 0;
  std::vector<std::array<int, 2>> sizes_;  // width, height per viewport
  std::vector<size_t> offsets_;            // of each viewport's pixels in a slot
  int slot_ = 0;                           // the slot this frame goes to
  bool writing_ = false;                   // its sequence is odd
  uint64_t sequence_ = 0;                  // of the slot being written
};

struct ShmFrame {
  uint64_t frame_index = 0;
  struct View {
    int width = 0, height = 0;
    std::vector<uint8_t> rgba;  // width * 4 bytes per row, row 0 at the top
  };
  std::vector<View> viewports;
};

class ShmFrameReader {
 public:
  // Maps /NAME read-only. kNotFound naming it; kUnavailable while the
  // renderer has not set it up yet (empty, or no magic yet: retry);
  // kPermissionDenied when it has group/other permissions (ShmSink never
  // makes such an object); kDataLoss when its header is not a ShmSink's
  // (magic, version, every size checked against the object's size).
  static Result<std::unique_ptr<ShmFrameReader>> Open(const std::string& name);
  ~ShmFrameReader();
  ShmFrameReader(const ShmFrameReader&) = delete;
  ShmFrameReader& operator=(const ShmFrameReader&) = delete;
  // The newest whole frame; kUnavailable before the first one, or when the
  // renderer overwrote the slot during every one of a few attempts;
  // kDataLoss, naming the field, when the header no longer fits the object.
  Result<ShmFrame> ReadLatest() const;

 private:
  ShmFrameReader() = default;
  std::string path_;
  int fd_ = -1;  // kept to notice an object that shrank (fstat per read)
  const uint8_t* base_ = nullptr;
  size_t bytes_ = 0;
};

}  // namespace cvbar
