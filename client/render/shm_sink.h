// ShmSink: rendered frames in POSIX shared memory, for a projector display
// process on the same machine (no copy through a pipe, no blocking: the
// renderer never waits for the display, the display always takes the
// newest whole frame).
//
// `--sink shm --out NAME` creates the object /NAME (Linux: /dev/shm/NAME)
// at the first frame, sized for that frame's viewports, and unlinks it at
// exit. Layout, little-endian, offsets in bytes:
//   0    char[4]  magic "CVSM"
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
  // Checks the name (1..200 characters of [A-Za-z0-9._-]); the object is
  // created at the first frame. kInvalidArgument naming the name otherwise.
  static Result<std::unique_ptr<ShmSink>> Create(const std::string& name);
  ~ShmSink() override;  // unmaps and unlinks
  Status Consume(const StereoFrame& frame, int viewport, const RgbaImageView& image) override;
  // Publishes the frame's slot as the newest whole frame.
  Status EndFrame(const StereoFrame& frame) override;

 private:
  explicit ShmSink(std::string name) : name_(std::move(name)) {}
  // Creates and maps the object for viewports of these sizes (width, height).
  Status Map(const std::vector<std::array<int, 2>>& sizes);
  // Copies one viewport into the slot being written (marking it odd first).
  void Write(int viewport, const RgbaImageView& image);
  uint8_t* CurrentSlot() const;  // the slot this frame is written to
  std::string name_;
  // The first frame is staged (its viewports' sizes are known at its end).
  std::vector<std::vector<uint8_t>> staged_;
  std::vector<std::array<int, 2>> staged_sizes_;
  uint8_t* base_ = nullptr;
  size_t bytes_ = 0;
  int viewports_ = 0;
  int slot_ = 0;           // the slot this frame goes to
  bool writing_ = false;   // its sequence is odd
  uint64_t sequence_ = 0;  // of the slot being written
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
  // Maps /NAME read-only. kNotFound naming it; kDataLoss when its header is
  // not a ShmSink's (magic, version, sizes checked against the object's size).
  static Result<std::unique_ptr<ShmFrameReader>> Open(const std::string& name);
  ~ShmFrameReader();
  // The newest whole frame; kUnavailable before the first one, or when the
  // renderer overwrote the slot during every one of a few attempts.
  Result<ShmFrame> ReadLatest() const;

 private:
  ShmFrameReader() = default;
  const uint8_t* base_ = nullptr;
  size_t bytes_ = 0;
};

}  // namespace cvbar
