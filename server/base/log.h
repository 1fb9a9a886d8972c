// One logging header for all of cvbar.
//
// Each module logs under a short name ("trackd", "render", "net"). The level
// is set once per process from --log-level or the CVBAR_LOG environment
// variable, either globally ("debug") or per module ("info,net=debug").
// Levels: error < warn < info < debug. Lines go to stderr as
//   [12.345 info trackd] 60.0 frame pairs/s, head tracked
//
//   CVBAR_LOG(kInfo, "trackd", "listening on %s:%d", addr.c_str(), port);
#pragma once

#include <functional>
#include <string>

namespace cvbar {

enum class LogLevel : int { kError = 0, kWarn = 1, kInfo = 2, kDebug = 3 };

// Parses "debug" or "warn,net=debug". Returns false (and changes nothing) on
// an unknown level name.
bool SetLogSpec(const std::string& spec);
// Reads CVBAR_LOG if set; call once at start.
void InitLogFromEnv();
bool LogEnabled(LogLevel level, const char* module);
void LogLine(LogLevel level, const char* module, const char* fmt, ...)
    __attribute__((format(printf, 3, 4)));

// Test hook: while a sink is set, every line that passes the level filter
// goes to it (the message without the time prefix) instead of stderr. An
// empty function restores stderr. The sink runs on the logging thread and
// must not log itself.
using LogSink =
    std::function<void(LogLevel level, const std::string& module, const std::string& message)>;
void SetLogSinkForTest(LogSink sink);

}  // namespace cvbar

#define CVBAR_LOG(level, module, ...)                                  \
  do {                                                                 \
    if (::cvbar::LogEnabled(::cvbar::LogLevel::level, module))         \
      ::cvbar::LogLine(::cvbar::LogLevel::level, module, __VA_ARGS__); \
  } while (0)
