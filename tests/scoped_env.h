// An environment variable set (or unset) for a scope, the old value restored
// when the object goes: the display fixtures point DISPLAY and
// WAYLAND_DISPLAY at their own servers with it.
//
//   ScopedEnv display("DISPLAY", std::string(":77"));
//   ScopedEnv no_wayland("WAYLAND_DISPLAY", std::nullopt);
#pragma once

#include <stdlib.h>

#include <optional>
#include <string>

namespace cvbar::testing_util {

class ScopedEnv {
 public:
  ScopedEnv(const char* name, const std::optional<std::string>& value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old;
    if (value) {
      setenv(name, value->c_str(), 1);
    } else {
      unsetenv(name);
    }
  }
  ~ScopedEnv() {
    if (old_) {
      setenv(name_, old_->c_str(), 1);
    } else {
      unsetenv(name_);
    }
  }
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;

 private:
  const char* name_;
  std::optional<std::string> old_;
};

}  // namespace cvbar::testing_util
