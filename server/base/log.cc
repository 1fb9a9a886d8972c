#include "server/base/log.h"

#include <algorithm>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>

#include "server/base/clock.h"
#include "server/base/status.h"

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

std::string LogEscape(std::string_view s, size_t max_bytes) {
  const size_t n = s.size() < max_bytes ? s.size() : max_bytes;
  std::string out;
  out.reserve(n + 8);
  for (size_t i = 0; i < n; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c == '\\' || c == '\'') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char hex[5];
      std::snprintf(hex, sizeof hex, "\\x%02x", c);
      out += hex;
    }
  }
  if (n < s.size()) out += "...(" + std::to_string(s.size()) + " bytes)";
  return out;
}

LogRateLimiter::LogRateLimiter(int burst, int64_t interval_ns, size_t max_keys)
    : burst_(burst), interval_ns_(interval_ns), max_keys_(max_keys) {
  CVBAR_CHECK(burst >= 1 && interval_ns >= 1 && max_keys >= 1);
  overflow_.tokens = burst;
}

void LogRateLimiter::Refill(Bucket* b, int64_t now_ns) const {
  if (now_ns <= b->refilled_ns) return;
  const double earned = static_cast<double>(now_ns - b->refilled_ns) / interval_ns_;
  b->tokens = std::min<double>(burst_, b->tokens + earned);
  b->refilled_ns = now_ns;
}

bool LogRateLimiter::Take(Bucket* b, int64_t now_ns, uint64_t* withheld) {
  Refill(b, now_ns);
  if (b->tokens < 1) {
    ++b->withheld;
    return false;
  }
  b->tokens -= 1;
  if (withheld) *withheld = b->withheld;
  b->withheld = 0;
  return true;
}

void LogRateLimiter::ForgetFullBuckets(int64_t now_ns) {
  // At most once per interval: a full table under a flood of new keys
  // must not cost a walk per line.
  if (pruned_ && now_ns - last_prune_ns_ < interval_ns_) return;
  pruned_ = true;
  last_prune_ns_ = now_ns;
  for (auto it = buckets_.begin(); it != buckets_.end();) {
    Refill(&it->second, now_ns);
    if (it->second.tokens >= burst_ && it->second.withheld == 0)
      it = buckets_.erase(it);
    else
      ++it;
  }
}

bool LogRateLimiter::Allow(const std::string& key, int64_t now_ns, uint64_t* withheld) {
  if (withheld) *withheld = 0;
  auto it = buckets_.find(key);
  if (it == buckets_.end()) {
    if (buckets_.size() >= max_keys_) ForgetFullBuckets(now_ns);
    if (buckets_.size() >= max_keys_) return Take(&overflow_, now_ns, withheld);
    it = buckets_.emplace(key, Bucket{static_cast<double>(burst_), now_ns, 0}).first;
  }
  return Take(&it->second, now_ns, withheld);
}

void SetLogSinkForTest(LogSink sink) {
  auto p = sink ? std::make_shared<const LogSink>(std::move(sink)) : nullptr;
  std::lock_guard<std::mutex> lock(State().mu);
  State().sink = std::move(p);
}

}  // namespace cvbar
