// Small file helpers. Every file cvbar writes goes through WriteFileAtomic:
// the bytes land in "<path>.tmp.<pid>" and are renamed over <path>, so a
// crash never leaves a half-written file behind.
#pragma once

#include <string>
#include <string_view>

#include "server/base/status.h"

namespace cvbar {

Status WriteFileAtomic(const std::string& path, std::string_view bytes);
Result<std::string> ReadFile(const std::string& path);

}  // namespace cvbar
