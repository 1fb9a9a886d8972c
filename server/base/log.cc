#include "server/base/log.h"

#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>

#include "server/base/clock.h"

namespace cvbar {
namespace {

struct LogState {
  std::mutex mu;
  LogLevel global = LogLevel::kInfo;
  std::map<std::string, LogLevel> per_module;
  int64_t start_ns = MonotonicNowNs();
  std::shared_ptr<const LogSink> sink;  // test hook; null: stderr
};

LogState& State() {
  static LogState s;
  return s;
}

bool ParseLevel(const std::string& s, LogLevel* out) {
  if (s == "error")
    *out = LogLevel::kError;
  else if (s == "warn")
    *out = LogLevel::kWarn;
  else if (s == "info")
    *out = LogLevel::kInfo;
  else if (s == "debug")
    *out = LogLevel::kDebug;
  else
    return false;
  return true;
}

const char* LevelName(LogLevel l) {
  switch (l) {
    case LogLevel::kError:
      return "error";
    case LogLevel::kWarn:
      return "warn";
    case LogLevel::kInfo:
      return "info";
    case LogLevel::kDebug:
      return "debug";
  }
  return "?";
}

}  // namespace

bool SetLogSpec(const std::string& spec) {
  LogLevel global = State().global;
  std::map<std::string, LogLevel> per_module;
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (item.empty()) continue;
    auto eq = item.find('=');
    LogLevel level;
    if (eq == std::string::npos) {
      if (!ParseLevel(item, &level)) return false;
      global = level;
    } else {
      if (!ParseLevel(item.substr(eq + 1), &level)) return false;
      per_module[item.substr(0, eq)] = level;
    }
  }
  std::lock_guard<std::mutex> lock(State().mu);
  State().global = global;
  State().per_module = std::move(per_module);
  return true;
}

void InitLogFromEnv() {
  if (const char* env = std::getenv("CVBAR_LOG")) {
    if (!SetLogSpec(env)) std::fprintf(stderr, "cvbar: ignoring invalid CVBAR_LOG=%s\n", env);
  }
}

bool LogEnabled(LogLevel level, const char* module) {
  LogState& s = State();
  std::lock_guard<std::mutex> lock(s.mu);
  auto it = s.per_module.find(module);
  LogLevel limit = it == s.per_module.end() ? s.global : it->second;
  return static_cast<int>(level) <= static_cast<int>(limit);
}

void LogLine(LogLevel level, const char* module, const char* fmt, ...) {
  char msg[1024];
  va_list ap;
  va_start(ap, fmt);
  std::vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  std::shared_ptr<const LogSink> sink;
  {
    std::lock_guard<std::mutex> lock(State().mu);
    sink = State().sink;
  }
  if (sink) {
    (*sink)(level, module, msg);
    return;
  }
  double t = static_cast<double>(MonotonicNowNs() - State().start_ns) * 1e-9;
  std::fprintf(stderr, "[%.3f %s %s] %s\n", t, LevelName(level), module, msg);
}

void SetLogSinkForTest(LogSink sink) {
  auto p = sink ? std::make_shared<const LogSink>(std::move(sink)) : nullptr;
  std::lock_guard<std::mutex> lock(State().mu);
  State().sink = std::move(p);
}

}  // namespace cvbar
