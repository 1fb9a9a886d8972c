// Lossless recordings of synchronised frame sets, and their deterministic
// replay.
//
// A recording (".cvbrec") is one file, all integers little-endian:
//
//   file header
//     char[8] magic "CVBREC1\0"
//     u32     format version (1)
//     u32     header size H in bytes, from the magic to the CRC inclusive
//     u32     codec: 1 = LZ4, 2 = zstd (what the writer tried; see per frame)
//     u32     camera count N
//     N x   { u32 width, u32 height, u32 name length L, L bytes name }
//     u32     CRC-32 (zlib) of the H - 4 bytes before it
//   frame record, repeated until the end of the file
//     u32     record marker "CVBF" (0x46425643)
//     u32     payload size P
//     P bytes payload
//               u64 set seq, i64 set t_capture_ns, u32 camera count N
//               N x { u64 frame seq, i64 t_capture_ns, u32 width, u32 height,
//                     u32 encoding (0 raw, 1 LZ4, 2 zstd of PNG-"Up"
//                     residuals: pixel - pixel above, mod 256), u32 raw size
//                     (width * height * 3; 0: the camera delivered nothing),
//                     u32 stored size S, S bytes }
//     u32     CRC-32 of the 8 + P bytes from the marker on
//
// Images are CV_8UC3 BGR rows without padding, so replay is bit-exact.
// Every record is assembled in memory and written with one write(2): a crash
// of the writing process loses at most the set being written, never an
// earlier one (fsync_every > 0 bounds what a power cut can lose as well).
// A reader returns every complete record of a damaged file, then DATA_LOSS
// naming the file and the frame index ("rec.cvbrec: frame 57: truncated").
// It trusts no size before checking it: a record's payload against the bytes
// left in the file, each frame's width and height against its camera's
// nominal size in the header (at most 16384 a side where that is 0), the
// stored bytes against what the encoding can inflate to, and a zstd frame's
// declared content size against width x height x 3 -- all before allocating
// or decompressing, so a forged record costs no memory.
//
//   auto writer = RecordingWriter::Create("run.cvbrec", HeaderFor(set, names)).value();
//   writer->Append(set);          // for every set
//   writer->Close();
//   RecordingSource replay({.path = "run.cvbrec"});
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <thread>

#include "server/sources/frame_source.h"
#include "server/sources/source_util.h"

namespace cvbar {

// kZstd (default): zstd level 1 over "Up" residuals, ~2:1 on noisy camera
// images, ~300 sets/s written and ~550 read per core (2 x 640x480).
// kLz4: ~1.0:1 on such images (sensor noise defeats LZ77), but ~500 sets/s
// written and ~1100 read; for disks that are faster than the CPU.
// (tests/sources/sources_bench.cc measures both.)
enum class RecordingCodec : uint32_t { kLz4 = 1, kZstd = 2 };

struct RecordingCamera {
  std::string name;
  // Nominal size, in [0, 16384] (0 unknown); each frame carries its own,
  // never larger than this (16384 where it is 0).
  int width = 0;
  int height = 0;
};

struct RecordingHeader {
  std::vector<RecordingCamera> cameras;
  RecordingCodec codec = RecordingCodec::kZstd;
};

// A header describing the cameras of `set` (sizes from its frames).
RecordingHeader HeaderFor(const FrameSet& set, const std::vector<std::string>& names,
                          RecordingCodec codec = RecordingCodec::kZstd);

class RecordingWriter {
 public:
  struct Options {
    int zstd_level = 1;        // 1 (fast) .. 19
    int lz4_acceleration = 1;  // >= 1; higher is faster and compresses less
    int fsync_every = 0;       // fsync after every n sets; 0: only at Close()
  };
  // Creates (truncates) path and writes the header. Errors name the path.
  static Result<std::unique_ptr<RecordingWriter>> Create(const std::string& path,
                                                         RecordingHeader header, Options options);
  static Result<std::unique_ptr<RecordingWriter>> Create(const std::string& path,
                                                         RecordingHeader header) {
    return Create(path, std::move(header), Options{});
  }
  ~RecordingWriter();  // closes (errors are logged)

  // Appends one set; its camera count must match the header (frames may be
  // empty or smaller than the nominal size, never larger: INVALID_ARGUMENT
  // naming the camera). Images must be CV_8UC3.
  Status Append(const FrameSet& set);
  // Flushes, fsyncs and closes; later Appends fail.
  Status Close();
  uint64_t sets_written() const { return sets_; }
  uint64_t bytes_written() const { return bytes_; }  // file size so far
  const std::string& path() const { return path_; }

 private:
  RecordingWriter(std::string path, int fd, RecordingHeader header, Options options);
  struct Codecs;
  std::string path_;
  int fd_ = -1;
  RecordingHeader header_;
  Options options_;
  std::unique_ptr<Codecs> codecs_;
  std::vector<uint8_t> record_;
  uint64_t sets_ = 0, bytes_ = 0;
};

class RecordingReader {
 public:
  // Reads and checks the header: NOT_FOUND, or DATA_LOSS "x: not a cvbar
  // recording" / "x: header CRC mismatch".
  static Result<std::unique_ptr<RecordingReader>> Open(const std::string& path);
  ~RecordingReader();

  const RecordingHeader& header() const { return header_; }
  // The next set; OUT_OF_RANGE at a clean end of the file; DATA_LOSS naming
  // the file and the frame index for a truncated or corrupt record (sticky).
  Result<FrameSet> Next();
  uint64_t frame_index() const { return index_; }  // sets returned so far

 private:
  RecordingReader(std::string path, std::FILE* file, RecordingHeader header);
  struct Codecs;
  std::string path_;
  std::FILE* file_ = nullptr;
  RecordingHeader header_;
  std::unique_ptr<Codecs> codecs_;
  std::vector<uint8_t> record_;
  uint64_t index_ = 0;
  Status sticky_;
};

// Replays a recording as a FrameSource: the same bytes and timestamps every
// run. realtime = true delivers set k at Start() + (t_k - t_0) of the
// recorded set times.
class RecordingSource : public FrameSource {
 public:
  struct Options {
    std::string path;
    bool realtime = false;
  };
  explicit RecordingSource(Options options);
  std::string Describe() const override;
  int camera_count() const override;  // 0 before Start()
  Status Start() override;            // opens the file (errors of RecordingReader::Open)
  Result<FrameSet> Next() override;
  std::vector<CameraStatus> camera_status() const override;
  void Stop() override { stop_.Stop(); }

 private:
  Options options_;
  StopSignal stop_;
  std::unique_ptr<RecordingReader> reader_;
  std::unique_ptr<StatusBoard> board_;
  int64_t start_ns_ = 0, first_t_ns_ = 0;
  bool first_ = true;
};

// A FrameSource wrapper that records what passes through it: attach a
// recording to any running source (StartRecording / StopRecording may be
// called from any thread while another calls Next()). Writing happens on a
// background thread so the pipeline is not slowed; when the disk cannot keep
// up, sets beyond a queue of 16 are left out of the recording (counted in
// recording_dropped(), the pipeline still gets them).
class RecordingTap : public FrameSource {
 public:
  explicit RecordingTap(std::unique_ptr<FrameSource> inner);
  ~RecordingTap() override;

  // Records from the next set on; the header comes from that set and the
  // inner source's camera names. Fails if the file cannot be created.
  Status StartRecording(const std::string& path, RecordingCodec codec = RecordingCodec::kZstd);
  // Writes what is queued and closes the file; returns the first write error.
  Status StopRecording();
  bool recording() const;
  uint64_t recording_dropped() const;

  FrameSource& inner() { return *inner_; }
  std::string Describe() const override { return inner_->Describe() + " + recording tap"; }
  int camera_count() const override { return inner_->camera_count(); }
  Status Start() override { return inner_->Start(); }
  Result<FrameSet> Next() override;
  std::vector<CameraStatus> camera_status() const override { return inner_->camera_status(); }
  void Stop() override;
  std::optional<Rig> BuiltinRig() const override { return inner_->BuiltinRig(); }
  bool live() const override { return inner_->live(); }

 private:
  void WriterLoop();

  std::unique_ptr<FrameSource> inner_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::string pending_path_;  // set by StartRecording, opened at the next set
  RecordingCodec pending_codec_ = RecordingCodec::kZstd;
  std::unique_ptr<RecordingWriter> writer_;
  std::deque<FrameSet> queue_;
  std::thread thread_;
  bool active_ = false, closing_ = false;
  Status write_error_;
  uint64_t dropped_ = 0;
};

}  // namespace cvbar
