#include "server/sources/recording.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>
#include <zlib.h>
#include <zstd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "server/sources/synthetic_source.h"

namespace cvbar {
namespace {

namespace fs = std::filesystem;

std::string TempPath(const std::string& name) {
  static int counter = 0;
  return (fs::path(testing::TempDir()) / ("cvbar_rec_" + std::to_string(::getpid()) + "_" +
                                          std::to_string(counter++) + "_" + name))
      .string();
}

std::unique_ptr<SyntheticSource> SmallSynthetic(const std::string& scene, int64_t frames) {
  SyntheticRigOptions ro;
  ro.width = 320;
  ro.height = 240;
  ro.focal_px = 300;
  const Rig cams = MakeSyntheticCameras(ro);
  SyntheticSource::Options o;
  o.frame_count = frames;
  auto s = std::make_unique<SyntheticSource>(SyntheticRig(ro, SceneByName(scene, cams).value()), o);
  EXPECT_TRUE(s->Start().ok());
  return s;
}

std::vector<FrameSet> Collect(FrameSource* source, int n) {
  std::vector<FrameSet> sets;
  for (int k = 0; k < n; ++k) sets.push_back(source->Next().value());
  return sets;
}

void ExpectSameSets(const FrameSet& a, const FrameSet& b) {
  EXPECT_EQ(a.seq, b.seq);
  EXPECT_EQ(a.t_capture_ns, b.t_capture_ns);
  ASSERT_EQ(a.frames.size(), b.frames.size());
  for (size_t c = 0; c < a.frames.size(); ++c) {
    EXPECT_EQ(a.frames[c].seq, b.frames[c].seq);
    EXPECT_EQ(a.frames[c].t_capture_ns, b.frames[c].t_capture_ns);
    ASSERT_EQ(a.frames[c].ok(), b.frames[c].ok());
    if (!a.frames[c].ok()) continue;
    ASSERT_EQ(a.frames[c].image.size(), b.frames[c].image.size());
    EXPECT_EQ(cv::norm(a.frames[c].image, b.frames[c].image, cv::NORM_INF), 0) << "camera " << c;
  }
}

std::string WriteRecording(const std::vector<FrameSet>& sets, RecordingCodec codec) {
  const std::string path = TempPath("rec.cvbrec");
  auto w = RecordingWriter::Create(path, HeaderFor(sets[0], {"left", "right"}, codec)).value();
  for (const auto& s : sets) EXPECT_TRUE(w->Append(s).ok());
  EXPECT_EQ(w->sets_written(), sets.size());
  EXPECT_TRUE(w->Close().ok());
  EXPECT_EQ(static_cast<uint64_t>(fs::file_size(path)), w->bytes_written());
  return path;
}

class RecordingCodecTest : public testing::TestWithParam<RecordingCodec> {};

TEST_P(RecordingCodecTest, ReplayIsBitExact) {
  auto source = SmallSynthetic("default", 8);
  std::vector<FrameSet> sets = Collect(source.get(), 8);
  // An empty frame (a camera that delivered nothing) and a non-continuous
  // image (a ROI) survive as well.
  sets[3].frames[1].image = cv::Mat();
  sets[5].frames[0].image = sets[5].frames[0].image(cv::Rect(10, 20, 100, 50));
  const std::string path = WriteRecording(sets, GetParam());

  for (int run = 0; run < 2; ++run) {  // the same bytes every run
    auto reader = RecordingReader::Open(path).value();
    EXPECT_EQ(reader->header().cameras.size(), 2u);
    EXPECT_EQ(reader->header().cameras[0].name, "left");
    EXPECT_EQ(reader->header().cameras[1].width, 320);
    EXPECT_EQ(reader->header().codec, GetParam());
    for (const auto& expected : sets) {
      Result<FrameSet> got = reader->Next();
      ASSERT_TRUE(got.ok()) << got.status().ToString();
      ExpectSameSets(*got, expected);
    }
    const Result<FrameSet> end = reader->Next();
    EXPECT_EQ(end.status().code(), StatusCode::kOutOfRange);
    EXPECT_EQ(reader->frame_index(), 8u);
  }
  fs::remove(path);
}

INSTANTIATE_TEST_SUITE_P(Codecs, RecordingCodecTest,
                         testing::Values(RecordingCodec::kLz4, RecordingCodec::kZstd));

TEST(Recording, IncompressibleImagesAreStoredRaw) {
  FrameSet set;
  set.frames.resize(1);
  set.frames[0].image = cv::Mat(64, 64, CV_8UC3);
  cv::randu(set.frames[0].image, 0, 256);
  const std::string path = TempPath("noise.cvbrec");
  auto w = RecordingWriter::Create(path, HeaderFor(set, {"n"})).value();
  ASSERT_TRUE(w->Append(set).ok());
  ASSERT_TRUE(w->Close().ok());
  auto r = RecordingReader::Open(path).value();
  ExpectSameSets(r->Next().value(), set);
  fs::remove(path);
}

TEST(Recording, TruncatedFileKeepsCompleteFramesThenReportsDataLoss) {
  auto source = SmallSynthetic("bar_same", 5);
  const std::vector<FrameSet> sets = Collect(source.get(), 5);
  const std::string path = WriteRecording(sets, RecordingCodec::kLz4);
  fs::resize_file(path, fs::file_size(path) - 1000);  // a crash in the middle of set 4
  auto reader = RecordingReader::Open(path).value();
  for (int k = 0; k < 4; ++k) {
    Result<FrameSet> got = reader->Next();
    ASSERT_TRUE(got.ok()) << k << ": " << got.status().ToString();
    ExpectSameSets(*got, sets[static_cast<size_t>(k)]);
  }
  const Result<FrameSet> bad = reader->Next();
  EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(bad.status().message().rfind(path + ": frame 4: truncated", 0), 0u)
      << bad.status().message();
  EXPECT_EQ(reader->Next().status().code(), StatusCode::kDataLoss);  // sticky
  fs::remove(path);
}

uint64_t RecordOffset(const std::string& path, int k);

TEST(Recording, CutInsideARecordPrefixIsTruncation) {
  auto source = SmallSynthetic("default", 2);
  const std::vector<FrameSet> sets = Collect(source.get(), 2);
  const std::string path = WriteRecording(sets, RecordingCodec::kLz4);
  fs::resize_file(path, RecordOffset(path, 1) + 5);
  auto reader = RecordingReader::Open(path).value();
  ASSERT_TRUE(reader->Next().ok());
  EXPECT_EQ(reader->Next().status().message(),
            path + ": frame 1: truncated (record header cut short)");
  fs::remove(path);
}

// Offset of record k's first byte (after the header).
uint64_t RecordOffset(const std::string& path, int k) {
  std::ifstream f(path, std::ios::binary);
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  auto u32 = [&](uint64_t at) {
    return uint32_t{bytes[at]} | uint32_t{bytes[at + 1]} << 8 | uint32_t{bytes[at + 2]} << 16 |
           uint32_t{bytes[at + 3]} << 24;
  };
  uint64_t at = u32(12);  // header size
  for (int i = 0; i < k; ++i) at += 8 + u32(at + 4) + 4;
  return at;
}

void FlipByte(const std::string& path, uint64_t at) {
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(static_cast<std::streamoff>(at));
  char c;
  f.get(c);
  f.seekp(static_cast<std::streamoff>(at));
  f.put(static_cast<char>(c ^ 0x5a));
}

TEST(Recording, CorruptPayloadFailsTheCrc) {
  auto source = SmallSynthetic("default", 4);
  const std::vector<FrameSet> sets = Collect(source.get(), 4);
  const std::string path = WriteRecording(sets, RecordingCodec::kZstd);
  FlipByte(path, RecordOffset(path, 2) + 500);  // inside set 2's image bytes
  auto reader = RecordingReader::Open(path).value();
  ASSERT_TRUE(reader->Next().ok());
  ASSERT_TRUE(reader->Next().ok());
  const Result<FrameSet> bad = reader->Next();
  EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(bad.status().message(), path + ": frame 2: corrupt (CRC mismatch)");
  fs::remove(path);
}

TEST(Recording, CorruptSizeOrMarkerIsDetected) {
  auto source = SmallSynthetic("default", 3);
  const std::vector<FrameSet> sets = Collect(source.get(), 3);
  {
    const std::string path = WriteRecording(sets, RecordingCodec::kLz4);
    FlipByte(path, RecordOffset(path, 1) + 6);  // high byte of set 1's payload size
    auto reader = RecordingReader::Open(path).value();
    ASSERT_TRUE(reader->Next().ok());
    const Result<FrameSet> bad = reader->Next();
    EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss);
    EXPECT_NE(bad.status().message().find(": frame 1: "), std::string::npos)
        << bad.status().message();
    fs::remove(path);
  }
  {
    const std::string path = WriteRecording(sets, RecordingCodec::kLz4);
    FlipByte(path, RecordOffset(path, 2) + 4);  // low byte of set 2's size: lands mid-file
    auto reader = RecordingReader::Open(path).value();
    ASSERT_TRUE(reader->Next().ok());
    ASSERT_TRUE(reader->Next().ok());
    EXPECT_EQ(reader->Next().status().code(), StatusCode::kDataLoss);
    fs::remove(path);
  }
  {
    const std::string path = WriteRecording(sets, RecordingCodec::kLz4);
    FlipByte(path, RecordOffset(path, 0));  // the record marker
    auto reader = RecordingReader::Open(path).value();
    EXPECT_EQ(reader->Next().status().message(), path + ": frame 0: corrupt (no record marker)");
    fs::remove(path);
  }
}

// One frame of a record laid out by hand (the format in recording.h).
struct ForgedFrame {
  uint32_t width = 0, height = 0, encoding = 0, raw = 0;
  std::vector<uint8_t> stored;
};

// Appends a record with a valid marker, size and CRC, so that only the frame
// fields themselves are lies.
void AppendForgedRecord(const std::string& path, uint64_t seq,
                        const std::vector<ForgedFrame>& frames) {
  std::vector<uint8_t> r;
  auto u32 = [&](uint32_t v) {
    for (int i = 0; i < 4; ++i) r.push_back(static_cast<uint8_t>(v >> (8 * i)));
  };
  auto u64 = [&](uint64_t v) {
    for (int i = 0; i < 8; ++i) r.push_back(static_cast<uint8_t>(v >> (8 * i)));
  };
  u32(0x46425643);  // "CVBF"
  u32(0);           // payload size, patched below
  u64(seq);
  u64(seq * 1000);
  u32(static_cast<uint32_t>(frames.size()));
  for (const ForgedFrame& f : frames) {
    u64(seq);
    u64(seq * 1000);
    u32(f.width);
    u32(f.height);
    u32(f.encoding);
    u32(f.raw);
    u32(static_cast<uint32_t>(f.stored.size()));
    r.insert(r.end(), f.stored.begin(), f.stored.end());
  }
  const uint32_t payload = static_cast<uint32_t>(r.size() - 8);
  for (int i = 0; i < 4; ++i) r[4 + i] = static_cast<uint8_t>(payload >> (8 * i));
  u32(static_cast<uint32_t>(crc32(0L, r.data(), static_cast<uInt>(r.size()))));
  std::ofstream(path, std::ios::binary | std::ios::app)
      .write(reinterpret_cast<const char*>(r.data()), static_cast<std::streamsize>(r.size()));
}

// A well-formed empty frame (the camera delivered nothing).
ForgedFrame EmptyFrame() { return {}; }

// Two good sets of the 320x240 rig, then one forged set 2 made of `first`
// and an empty frame.
std::string RecordingWithForgedSet(const ForgedFrame& first) {
  auto source = SmallSynthetic("default", 2);
  const std::string path = WriteRecording(Collect(source.get(), 2), RecordingCodec::kZstd);
  AppendForgedRecord(path, 2, {first, EmptyFrame()});
  return path;
}

// The message of the DATA_LOSS that ends reading `path` after its good sets.
std::string DataLossAfterGoodSets(const std::string& path, int good_sets) {
  auto reader = RecordingReader::Open(path).value();
  for (int k = 0; k < good_sets; ++k) {
    Result<FrameSet> set = reader->Next();
    if (!set.ok()) return "set " + std::to_string(k) + " failed: " + set.status().ToString();
  }
  const Result<FrameSet> bad = reader->Next();
  if (bad.ok()) return "the forged set loaded";
  if (bad.status().code() != StatusCode::kDataLoss) return bad.status().ToString();
  return bad.status().message();
}

TEST(Recording, ForgedFrameSizeIsRefusedBeforeAllocating) {
  // 36000 x 36000 x 3 = 3.9 GB fits the u32 raw size; the header says 320x240.
  ForgedFrame huge{36000, 36000, 1, 36000u * 36000u * 3u, std::vector<uint8_t>(16, 0)};
  std::string path = RecordingWithForgedSet(huge);
  EXPECT_EQ(DataLossAfterGoodSets(path, 2),
            path +
                ": frame 2: camera 0: 36000x36000 frame is larger than the recording's "
                "320x240 for 'left'");
  fs::remove(path);

  // 65535 x 65535 x 3 overflows the u32 raw size: the sizes disagree.
  ForgedFrame wrapped{65535, 65535, 1, static_cast<uint32_t>(65535ull * 65535ull * 3ull),
                      std::vector<uint8_t>(16, 0)};
  path = RecordingWithForgedSet(wrapped);
  EXPECT_NE(DataLossAfterGoodSets(path, 2).find(
                path + ": frame 2: camera 0: size does not match its pixels (65535x65535"),
            std::string::npos);
  fs::remove(path);

  // Within the header's size, but 16 LZ4 bytes cannot inflate to 230400.
  ForgedFrame lz4{320, 240, 1, 320 * 240 * 3, std::vector<uint8_t>(16, 0)};
  path = RecordingWithForgedSet(lz4);
  EXPECT_EQ(DataLossAfterGoodSets(path, 2),
            path + ": frame 2: camera 0: LZ4 block of 16 bytes cannot hold 230400");
  fs::remove(path);
}

TEST(Recording, ZstdContentSizeMustMatchTheFrame) {
  // A real zstd frame of 1000 bytes where the 320x240 image needs 230400.
  std::vector<uint8_t> zeros(1000, 0), z(ZSTD_compressBound(zeros.size()));
  z.resize(ZSTD_compress(z.data(), z.size(), zeros.data(), zeros.size(), 1));
  std::string path = RecordingWithForgedSet({320, 240, 2, 320 * 240 * 3, z});
  EXPECT_EQ(DataLossAfterGoodSets(path, 2),
            path +
                ": frame 2: camera 0: zstd frame declares 1000 bytes, the 320x240 image "
                "needs 230400");
  fs::remove(path);

  path = RecordingWithForgedSet({320, 240, 2, 320 * 240 * 3, std::vector<uint8_t>(40, 7)});
  EXPECT_EQ(DataLossAfterGoodSets(path, 2),
            path + ": frame 2: camera 0: zstd frame has no content size");
  fs::remove(path);
}

TEST(Recording, HighlyCompressibleFramesStillReplay) {
  // A black image is LZ4's best case (close to 255:1): the ratio bound holds.
  FrameSet set;
  set.frames.resize(2);
  set.frames[0].image = cv::Mat::zeros(480, 640, CV_8UC3);
  set.frames[1].image = cv::Mat(480, 640, CV_8UC3, cv::Scalar(255, 255, 255));
  for (RecordingCodec codec : {RecordingCodec::kLz4, RecordingCodec::kZstd}) {
    const std::string path = TempPath("black.cvbrec");
    auto w = RecordingWriter::Create(path, HeaderFor(set, {"a", "b"}, codec)).value();
    ASSERT_TRUE(w->Append(set).ok());
    ASSERT_TRUE(w->Close().ok());
    auto r = RecordingReader::Open(path).value();
    Result<FrameSet> got = r->Next();
    ASSERT_TRUE(got.ok()) << got.status().ToString();
    ExpectSameSets(*got, set);
    fs::remove(path);
  }
}

TEST(Recording, WriterRefusesFramesLargerThanTheHeader) {
  FrameSet set;
  set.frames.resize(1);
  set.frames[0].image = cv::Mat::zeros(24, 32, CV_8UC3);
  const std::string path = TempPath("grow.cvbrec");
  auto w = RecordingWriter::Create(path, HeaderFor(set, {"cam"})).value();
  FrameSet bigger = set;
  bigger.frames[0].image = cv::Mat::zeros(24, 33, CV_8UC3);
  const Status st = w->Append(bigger);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), path +
                              ": camera 0: 33x24 frame is larger than the recording's 32x24 "
                              "for 'cam'");
  FrameSet smaller = set;
  smaller.frames[0].image = cv::Mat::zeros(10, 10, CV_8UC3);
  EXPECT_TRUE(w->Append(smaller).ok());
  ASSERT_TRUE(w->Close().ok());
  fs::remove(path);
}

#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
// Reads a forged, a truncated and a CRC-corrupt recording under an address
// space limit of what the process already maps plus 256 MiB: a reader that
// believed the forged 3.9 GB size would die here instead of exiting 0.
// Returns the exit code: 0 when each ends in DATA_LOSS naming a frame.
int ReadDamagedRecordingsWithLittleMemory(const std::vector<std::string>& paths) {
  long pages = 0;  // NOLINT(runtime/int): statm's type
  if (std::FILE* f = std::fopen("/proc/self/statm", "r")) {
    if (std::fscanf(f, "%ld", &pages) != 1) pages = 0;
    std::fclose(f);
  }
  if (pages <= 0) return 2;
  const rlim_t limit =
      static_cast<rlim_t>(pages) * static_cast<rlim_t>(::getpagesize()) + (rlim_t{256} << 20);
  const rlimit rl{limit, limit};
  if (::setrlimit(RLIMIT_AS, &rl) != 0) return 3;
  for (const std::string& path : paths) {
    auto reader = RecordingReader::Open(path);
    if (!reader.ok()) return 4;
    Result<FrameSet> set = (*reader)->Next();
    while (set.ok()) set = (*reader)->Next();
    if (set.status().code() != StatusCode::kDataLoss ||
        set.status().message().find(": frame ") == std::string::npos) {
      std::fprintf(stderr, "%s\n", set.status().ToString().c_str());
      return 5;
    }
  }
  return 0;
}

TEST(RecordingDeathTest, DamagedRecordingsNeedNoHugeAllocation) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  ForgedFrame huge{36000, 36000, 1, 36000u * 36000u * 3u, std::vector<uint8_t>(16, 0)};
  const std::string forged = RecordingWithForgedSet(huge);
  auto source = SmallSynthetic("default", 3);
  const std::vector<FrameSet> sets = Collect(source.get(), 3);
  const std::string truncated = WriteRecording(sets, RecordingCodec::kZstd);
  fs::resize_file(truncated, RecordOffset(truncated, 2) + 100);
  const std::string corrupt = WriteRecording(sets, RecordingCodec::kLz4);
  FlipByte(corrupt, RecordOffset(corrupt, 1) + 300);
  const std::vector<std::string> paths = {forged, truncated, corrupt};
  EXPECT_EXIT(
      {
        const int rc = ReadDamagedRecordingsWithLittleMemory(paths);
        for (const std::string& p : paths) fs::remove(p);
        std::exit(rc);
      },
      testing::ExitedWithCode(0), "");
  fs::remove(forged);
  fs::remove(truncated);
  fs::remove(corrupt);
}
#endif

TEST(Recording, BadHeadersAreRejected) {
  const std::string path = TempPath("bad.cvbrec");
  {
    std::ofstream f(path, std::ios::binary);
    f << "PNG and other things that are not recordings";
  }
  EXPECT_EQ(RecordingReader::Open(path).status().message(),
            path + ": not a cvbar recording (no CVBREC1 header)");
  auto source = SmallSynthetic("default", 1);
  const std::vector<FrameSet> sets = Collect(source.get(), 1);
  const std::string good = WriteRecording(sets, RecordingCodec::kLz4);
  FlipByte(good, 30);  // inside the camera list
  EXPECT_EQ(RecordingReader::Open(good).status().message(), good + ": header CRC mismatch");
  EXPECT_EQ(RecordingReader::Open(TempPath("none")).status().code(), StatusCode::kNotFound);
  fs::remove(path);
  fs::remove(good);
}

TEST(Recording, WriterChecksTheSetShape) {
  auto source = SmallSynthetic("default", 1);
  FrameSet set = source->Next().value();
  const std::string path = TempPath("shape.cvbrec");
  auto w = RecordingWriter::Create(path, HeaderFor(set, {})).value();
  FrameSet three = set;
  three.frames.push_back(set.frames[0]);
  EXPECT_EQ(w->Append(three).code(), StatusCode::kInvalidArgument);
  FrameSet grey = set;
  grey.frames[0].image = cv::Mat(4, 4, CV_8UC1);
  EXPECT_EQ(w->Append(grey).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(w->Close().ok());
  EXPECT_EQ(w->Append(set).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(
      RecordingWriter::Create("/nonexistent-dir/x.cvbrec", HeaderFor(set, {})).status().code(),
      StatusCode::kUnavailable);
  fs::remove(path);
}

TEST(RecordingSource, ReplaysThroughTheFactory) {
  auto source = SmallSynthetic("stop", 6);
  const std::vector<FrameSet> sets = Collect(source.get(), 6);
  const std::string path = WriteRecording(sets, RecordingCodec::kLz4);
  SourceConfig c;
  c.kind = "recording";
  c.recording.path = path;
  auto replay = MakeFrameSource(c).value();
  EXPECT_EQ(replay->Next().status().code(), StatusCode::kFailedPrecondition);
  ASSERT_TRUE(replay->Start().ok());
  EXPECT_EQ(replay->camera_count(), 2);
  for (const auto& s : sets) ExpectSameSets(replay->Next().value(), s);
  EXPECT_EQ(replay->Next().status().code(), StatusCode::kOutOfRange);
  const auto st = replay->camera_status();
  EXPECT_EQ(st[0].name, "left");
  EXPECT_EQ(st[1].frames_delivered, 6u);
  fs::remove(path);
}

TEST(RecordingTap, AttachesToARunningSource) {
  RecordingTap tap(SmallSynthetic("default", 20));
  std::vector<FrameSet> seen;
  for (int k = 0; k < 5; ++k) seen.push_back(tap.Next().value());  // not recorded
  const std::string path = TempPath("tap.cvbrec");
  ASSERT_TRUE(tap.StartRecording(path, RecordingCodec::kZstd).ok());
  EXPECT_TRUE(tap.recording());
  std::vector<FrameSet> recorded;
  for (int k = 0; k < 10; ++k) recorded.push_back(tap.Next().value());
  ASSERT_TRUE(tap.StopRecording().ok());
  EXPECT_FALSE(tap.recording());
  ASSERT_TRUE(tap.Next().ok());  // the source keeps running
  EXPECT_EQ(tap.recording_dropped(), 0u);
  auto reader = RecordingReader::Open(path).value();
  EXPECT_EQ(reader->header().cameras[1].name, "right");
  for (const auto& s : recorded) ExpectSameSets(reader->Next().value(), s);
  EXPECT_EQ(reader->Next().status().code(), StatusCode::kOutOfRange);
  EXPECT_EQ(recorded.front().seq, 5u);
  EXPECT_EQ(tap.StartRecording("/nonexistent-dir/x.cvbrec").code(), StatusCode::kUnavailable);
  tap.Stop();
  fs::remove(path);
}

}  // namespace
}  // namespace cvbar
