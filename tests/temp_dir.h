// A fresh folder under /tmp for one test, removed with everything in it when
// the object goes.
//
//   TempDir dir;
//   WriteFile(dir.File("rig.yaml"), ...);   // or dir / "rig.yaml"
#pragma once

#include <stdlib.h>

#include <filesystem>
#include <string>

namespace cvbar::testing_util {

class TempDir {
 public:
  TempDir() {
    char tmpl[] = "/tmp/cvbar_test_XXXXXX";
    const char* made = mkdtemp(tmpl);
    path_ = made != nullptr ? made : "";
  }
  ~TempDir() {
    std::error_code ec;
    if (!path_.empty()) std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::string& path() const { return path_; }
  std::string File(const std::string& name) const { return path_ + "/" + name; }
  std::string operator/(const std::string& name) const { return File(name); }

 private:
  std::string path_;
};

}  // namespace cvbar::testing_util
