// cvbar-render on DICOM folders (render_app.h): --list-series on a folder
// of two series written with GDCM (tests/volume/dicom_files.h), --series by
// index and by UID, the file's Window Center/Width as the default window,
// and the one-line exit-2 refusals of --series/--list-series.
#include <gtest/gtest.h>

#include <algorithm>
#include <sstream>
#include <string>
#include <vector>

#include "client/render/render_app.h"
#include "tests/temp_dir.h"
#include "tests/volume/dicom_files.h"

namespace cvbar {
namespace {

using cvbar::testing_util::TempDir;
using namespace volumetest;  // tests/volume/dicom_files.h

struct AppRun {
  int rc = 0;
  std::string out, err;
};

AppRun Main(std::vector<const char*> args) {
  args.insert(args.begin(), "cvbar-render");
  testing::internal::CaptureStdout();
  testing::internal::CaptureStderr();
  AppRun r;
  r.rc = RenderAppMain(static_cast<int>(args.size()), args.data());
  r.out = testing::internal::GetCapturedStdout();
  r.err = testing::internal::GetCapturedStderr();
  return r;
}

// Two series in one folder, file names interleaved: "a" 24x20x10 (window
// 40/400: -160..240 HU) and "b" 16x12x6 (window 300/1000: -200..800 HU).
struct TwoSeries {
  TempDir dir;
  std::string uid_a, uid_b;
  TwoSeries() {
    SeriesSpec a;
    a.description = "soft";
    a.name_prefix = "x";
    uid_a = WriteSeries(dir.path(), a, 1);
    SeriesSpec b;
    b.cols = 16, b.rows = 12, b.slices = 6;
    b.window_center = 300, b.window_width = 1000;
    b.description = "bone";
    b.name_prefix = "y";
    uid_b = WriteSeries(dir.path(), b, 2);
  }
  // ListDicomSeries' order: by UID.
  int IndexOf(const std::string& uid) const { return uid == std::min(uid_a, uid_b) ? 0 : 1; }
};

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

TEST(RenderDicomApp, ListSeriesPrintsOneLinePerSeriesAndExitsZero) {
  TwoSeries s;
  ASSERT_FALSE(s.uid_a.empty() || s.uid_b.empty());
  AppRun r = Main({"--volume", s.dir.path().c_str(), "--list-series"});
  ASSERT_EQ(r.rc, 0) << r.err;
  const std::vector<std::string> lines = Lines(r.out);
  ASSERT_EQ(lines.size(), 2u) << r.out;
  const std::string& a = lines[s.IndexOf(s.uid_a)];
  const std::string& b = lines[s.IndexOf(s.uid_b)];
  EXPECT_EQ(a.rfind(std::to_string(s.IndexOf(s.uid_a)) + " ", 0), 0u) << a;
  EXPECT_NE(a.find(s.uid_a), std::string::npos) << a;
  EXPECT_NE(a.find("24x20x10"), std::string::npos) << a;
  EXPECT_NE(a.find("'soft'"), std::string::npos) << a;
  EXPECT_NE(b.find(s.uid_b), std::string::npos) << b;
  EXPECT_NE(b.find("16x12x6"), std::string::npos) << b;
  EXPECT_NE(b.find("'bone'"), std::string::npos) << b;
  EXPECT_NE(b.find(" CT "), std::string::npos) << b;
}

// Renders one tiny frame of `series` and returns the run (its look line).
AppRun RenderSeries(const TwoSeries& s, const std::string& series,
                    std::vector<const char*> more = {}) {
  std::vector<const char*> args = {
      "--volume", s.dir.path().c_str(), "--head", "0,0,0.6", "--sink", "null", "--width",
      "32",       "--height",           "24"};
  if (!series.empty()) {
    args.push_back("--series");
    args.push_back(series.c_str());
  }
  args.insert(args.end(), more.begin(), more.end());
  return Main(args);
}

TEST(RenderDicomApp, SeriesByIndexOrUidRendersItWithTheFilesWindow) {
  TwoSeries s;
  ASSERT_FALSE(s.uid_a.empty() || s.uid_b.empty());
  const std::string index_b = std::to_string(s.IndexOf(s.uid_b));
  for (const std::string& pick : {index_b, s.uid_b}) {
    SCOPED_TRACE(pick);
    AppRun r = RenderSeries(s, pick);
    if (r.rc != 0 && r.err.find("no Vulkan") != std::string::npos) GTEST_FAIL() << r.err;
    ASSERT_EQ(r.rc, 0) << r.err;
    EXPECT_NE(r.out.find("look ct-bone (CT, the file's window), window -200.0..800.0 data units"),
              std::string::npos)
        << r.out;
  }
  AppRun a = RenderSeries(s, s.uid_a);
  ASSERT_EQ(a.rc, 0) << a.err;
  EXPECT_NE(a.out.find("the file's window), window -160.0..240.0"), std::string::npos) << a.out;
  // A preset asked for keeps its own window.
  AppRun preset = RenderSeries(s, s.uid_a, {"--preset", "ct-soft-tissue"});
  ASSERT_EQ(preset.rc, 0) << preset.err;
  EXPECT_NE(preset.out.find("window -100.0..300.0"), std::string::npos) << preset.out;
  AppRun window = RenderSeries(s, s.uid_a, {"--window", "-50,150"});
  ASSERT_EQ(window.rc, 0) << window.err;
  EXPECT_NE(window.out.find("(CT, --window), window -50.0..150.0"), std::string::npos)
      << window.out;
}

TEST(RenderDicomApp, SeveralSeriesNeedOneChosenAndBadChoicesAreOneLine) {
  TwoSeries s;
  ASSERT_FALSE(s.uid_a.empty() || s.uid_b.empty());
  AppRun none = RenderSeries(s, "");
  EXPECT_EQ(none.rc, 1);
  EXPECT_EQ(std::count(none.err.begin(), none.err.end(), '\n'), 1) << none.err;
  EXPECT_NE(none.err.find(s.uid_a), std::string::npos) << none.err;
  AppRun unknown = RenderSeries(s, "1.2.3.4");
  EXPECT_EQ(unknown.rc, 1);
  EXPECT_EQ(std::count(unknown.err.begin(), unknown.err.end(), '\n'), 1) << unknown.err;
  EXPECT_NE(unknown.err.find("1.2.3.4"), std::string::npos) << unknown.err;

  // Not DICOM, or a raw volume: a bad option, exit 2, one line.
  TempDir other;
  const std::string nifti = other.path() + "/head.nii.gz";
  AppRun series = Main({"--volume", nifti.c_str(), "--series", "0"});
  EXPECT_EQ(series.rc, 2);
  EXPECT_EQ(series.err,
            "cvbar-render: --series: " + nifti + " is not a DICOM folder, DICOMDIR or file\n");
  AppRun list = Main({"--volume", nifti.c_str(), "--list-series"});
  EXPECT_EQ(list.rc, 2);
  EXPECT_EQ(list.err,
            "cvbar-render: --list-series: " + nifti + " is not a DICOM folder, DICOMDIR or file\n");
  AppRun raw = Main({"--volume", "v.raw", "--raw-dims", "4,4,4", "--list-series"});
  EXPECT_EQ(raw.rc, 2);
  EXPECT_EQ(raw.err, "cvbar-render: --list-series: DICOM only, not with --raw-dims (see --help)\n");
}

}  // namespace
}  // namespace cvbar
