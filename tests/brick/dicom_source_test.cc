// The DICOM slice source (client/brick/slice_source.cc, MakeDicomSource): a
// phantom series written with GDCM (shuffled names, a tilted orientation,
// JPEG lossless) streamed file by file gives the slices, window and
// orientation of LoadDicom + MakeVolumeSource; a store is written from it;
// refusals are LoadDicom's one lines.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "client/brick/brick_store.h"
#include "client/brick/brick_writer.h"
#include "client/brick/slice_source.h"
#include "client/volume/dicom_reader.h"
#include "tests/temp_dir.h"
#include "tests/volume/dicom_files.h"

namespace cvbar {
namespace {

using cvbar::testing_util::TempDir;
using namespace volumetest;  // tests/volume/dicom_files.h

std::vector<uint8_t> SliceOf(SliceSource& s, int z) {
  const auto& m = s.meta();
  std::vector<uint8_t> out(size_t(m.dims[0]) * m.dims[1] * BrickVoxelBytes(m.type));
  Status st = s.ReadSlice(z, out.data());
  EXPECT_TRUE(st.ok()) << st.ToString();
  return out;
}

// The streamed source against the loaded volume's, slice by slice.
void ExpectSameAsLoaded(const std::string& path) {
  Result<Volume> v = LoadDicom(path);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  Result<std::unique_ptr<SliceSource>> s = MakeDicomSource(path);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  std::unique_ptr<SliceSource> loaded = MakeVolumeSource(*v);
  const SliceSource::Meta &a = (*s)->meta(), &b = loaded->meta();
  EXPECT_EQ(a.type, BrickVoxelType::kU16);
  EXPECT_EQ(a.type, b.type);
  EXPECT_EQ(a.dims, b.dims);
  EXPECT_EQ(a.window_low, b.window_low);
  EXPECT_EQ(a.window_high, b.window_high);
  EXPECT_LE(a.window_low, -1000);  // HU: air ... bone
  EXPECT_GE(a.window_high, 1200);
  EXPECT_EQ(a.spacing_m, b.spacing_m);
  EXPECT_EQ(a.ras_from_index, b.ras_from_index);
  EXPECT_TRUE(a.anatomical);
  EXPECT_EQ(a.anatomical, b.anatomical);
  for (int z = 0; z < a.dims[2]; ++z) EXPECT_EQ(SliceOf(**s, z), SliceOf(*loaded, z)) << z;
}

SeriesSpec Tilted(bool is_signed) {
  SeriesSpec s;
  s.is_signed = is_signed;
  if (is_signed) s.intercept = 0;
  const Eigen::Matrix3d rot =
      Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  s.row_dir = rot.col(0);
  s.col_dir = rot.col(1);
  return s;
}

TEST(DicomSource, StreamsTheSlicesLoadDicomGives) {
  for (bool is_signed : {false, true}) {
    SCOPED_TRACE(is_signed ? "signed" : "unsigned, intercept -1024");
    TempDir dir;
    ASSERT_FALSE(WriteSeries(dir.path(), Tilted(is_signed)).empty());
    ExpectSameAsLoaded(dir.path());
  }
}

TEST(DicomSource, CompressedSeriesStreamsToo) {
  TempDir dir, packed;
  ASSERT_FALSE(WriteSeries(dir.path(), Tilted(false)).empty());
  for (const auto& e : std::filesystem::directory_iterator(dir.path())) {
    ASSERT_TRUE(Transcode(e.path(), packed.File(e.path().filename()),
                          gdcm::TransferSyntax::JPEGLosslessProcess14_1));
  }
  ExpectSameAsLoaded(packed.path());
}

TEST(DicomSource, WritesAStoreThatOpens) {
  TempDir dir;
  const SeriesSpec spec = Tilted(false);
  ASSERT_FALSE(WriteSeries(dir.path(), spec).empty());
  Result<std::unique_ptr<SliceSource>> s = MakeDicomSource(dir.path());
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  BrickWriterOptions o;
  o.brick_edge = 8;
  Result<BrickWriteStats> st = WriteBrickStore(**s, dir.File("ct.cvbs"), o);
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  Result<std::unique_ptr<BrickStore>> store = BrickStore::Open(dir.File("ct.cvbs"));
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  EXPECT_EQ((*store)->dims(), (std::array<int, 3>{spec.cols, spec.rows, spec.slices}));
}

TEST(DicomSource, RefusalsAreLoadDicomsOneLines) {
  TempDir one, corrupt, packed, empty;
  SeriesSpec single;
  single.slices = 1;
  ASSERT_FALSE(WriteSeries(one.path(), single).empty());
  std::ofstream(empty.File("notes.txt")) << "not DICOM\n";
  ASSERT_FALSE(WriteSeries(corrupt.path(), SeriesSpec{}).empty());
  std::string victim;
  for (const auto& e : std::filesystem::directory_iterator(corrupt.path())) {
    ASSERT_TRUE(Transcode(e.path(), packed.File(e.path().filename()),
                          gdcm::TransferSyntax::JPEGLosslessProcess14_1));
    victim = packed.File(e.path().filename());
  }
  {  // Overwrite one slice's JPEG stream (from its SOI marker FF D8).
    std::fstream f(victim, std::ios::in | std::ios::out | std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(f)), {});
    const size_t soi = bytes.find("\xFF\xD8\xFF");
    ASSERT_NE(soi, std::string::npos);
    f.seekp(soi);
    const std::string junk(std::min<size_t>(200, bytes.size() - soi - 20), '\x5a');
    f.write(junk.data(), junk.size());
  }
  for (const std::string& path : {one.path(), empty.path(), packed.path()}) {
    SCOPED_TRACE(path);
    Result<Volume> v = LoadDicom(path);
    Result<std::unique_ptr<SliceSource>> s = MakeDicomSource(path);
    ASSERT_FALSE(v.ok());
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.status().code(), v.status().code());
    EXPECT_EQ(s.status().message(), v.status().message());
    EXPECT_EQ(s.status().message().find('\n'), std::string::npos);
  }
  EXPECT_NE(MakeDicomSource(packed.path()).status().message().find(victim), std::string::npos);
}

}  // namespace
}  // namespace cvbar
