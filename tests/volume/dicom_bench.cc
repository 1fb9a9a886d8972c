// scripts/bench's DICOM figures: `dicom_bench write DIR [COLS ROWS SLICES]`
// writes the CT phantom (tests/volume/dicom_files.h: air, water, bone) as an
// uncompressed int16 series, one file per slice (default 512x512x1000);
// `dicom_bench load DIR` times LoadDicom on it and prints seconds and peak RSS.
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "client/volume/dicom_reader.h"
#include "tests/volume/dicom_files.h"

namespace {

double PeakRssMb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1e3;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 2 ? argv[1] : "";
  const auto t0 = std::chrono::steady_clock::now();
  auto seconds = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  if (mode == "write") {
    cvbar::volumetest::SeriesSpec s;
    s.cols = argc > 3 ? std::atoi(argv[3]) : 512;
    s.rows = argc > 4 ? std::atoi(argv[4]) : 512;
    s.slices = argc > 5 ? std::atoi(argv[5]) : 1000;
    s.col_spacing_mm = s.row_spacing_mm = 0.7;
    s.step_mm = 1.25;
    s.is_signed = true;
    s.intercept = 0;
    std::filesystem::create_directories(argv[2]);
    if (cvbar::volumetest::WriteSeries(argv[2], s).empty()) {
      std::fprintf(stderr, "dicom_bench: cannot write %s\n", argv[2]);
      return 1;
    }
    std::printf("dicom_bench: wrote %dx%dx%d int16 slices to %s in %.2f s\n", s.cols, s.rows,
                s.slices, argv[2], seconds());
    return 0;
  }
  if (mode == "load") {
    cvbar::Result<cvbar::Volume> v = cvbar::LoadDicom(argv[2]);
    if (!v.ok()) {
      std::fprintf(stderr, "dicom_bench: %s\n", v.status().message().c_str());
      return 1;
    }
    std::printf("LoadDicom %s: %dx%dx%d in %.2f s, peak RSS %.0f MB\n", argv[2], v->dims[0],
                v->dims[1], v->dims[2], seconds(), PeakRssMb());
    return 0;
  }
  std::fprintf(stderr, "usage: dicom_bench write DIR [COLS ROWS SLICES] | load DIR\n");
  return 2;
}
