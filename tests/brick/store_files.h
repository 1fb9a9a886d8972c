// Brick store files for the store and writer tests: a temporary folder per
// test binary (removed when it ends), whole-file reads and writes, and a
// small in-memory volume.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "client/volume/volume.h"

namespace cvbar::bricktest {

namespace fs = std::filesystem;

inline fs::path TempDir() {
  return fs::temp_directory_path() / ("cvbar_brick_test_" + std::to_string(getpid()));
}
inline std::string TempPath(const std::string& name) {
  fs::create_directories(TempDir());
  return (TempDir() / name).string();
}
// Removes the test's stores when the binary ends.
class TempDirCleanup : public ::testing::Environment {
 public:
  void TearDown() override { fs::remove_all(TempDir()); }
};
inline const auto* const kCleanup = ::testing::AddGlobalTestEnvironment(new TempDirCleanup);

inline std::string ReadAll(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}
inline void WriteAll(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(bytes.data(), std::streamsize(bytes.size()));
}

inline Volume MakeVolume(std::array<int, 3> d, const std::vector<uint8_t>& v8,
                         const std::vector<uint16_t>& v16 = {}) {
  Volume v;
  v.dims = d;
  v.voxels = v8;
  v.voxels16 = v16;
  v.source = "test";
  return v;
}

}  // namespace cvbar::bricktest
