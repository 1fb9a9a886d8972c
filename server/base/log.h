// One logging header for all of cvbar.
//
// Each module logs under a short name ("trackd", "render", "net"). The level
// is set once per process from --log-level or the CVBAR_LOG environment
// variable, either globally ("debug") or per module ("info,net=debug").
// Levels: error < warn < info < debug. Lines go to stderr as
//   [12.345 info trackd] 60.0 frame pairs/s, head tracked
//
//   CVBAR_LOG(kInfo, "trackd", "listening on %s:%d", addr.c_str(), port);
//
// Lines that a remote peer can cause (a client's name, its errors, each of
// its connects) go through two guards, so that a peer can neither forge
// lines nor flood the log:
//   LogEscape       every peer-supplied string, before it is formatted:
//                   control characters, quotes and backslashes become
//                   escapes ("a\x0ab"), and it is cut to a bounded length
//   LogRateLimiter  per peer (its address): a burst of lines, then a steady
//                   rate; what is withheld is counted and reported with the
//                   next line that passes
//
//   static LogRateLimiter per_peer(/*burst=*/10, /*interval_ns=*/1'000'000'000);
//   uint64_t withheld = 0;
//   if (per_peer.Allow(address, MonotonicNowNs(), &withheld))
//     CVBAR_LOG(kInfo, "net", "client %s ('%s') subscribed", address.c_str(),
//               LogEscape(name).c_str());
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <unordered_map>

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

// `s` made safe to log: printable ASCII stays, except `\` and `'` which are
// escaped; every other byte (newline, ESC, UTF-8 bytes) becomes "\xNN".
// Longer input is cut after `max_bytes` input bytes and ends in
// "...(N bytes)". Never fails; the result is at most 4 * max_bytes + 24
// bytes.
std::string LogEscape(std::string_view s, size_t max_bytes = 64);

// Per-key token bucket for log lines (see the top of this file). Each key
// may log `burst` lines at once, then one more per `interval_ns`. At most
// `max_keys` keys are remembered: a key whose bucket is full again is
// forgotten when room is needed (it would behave as a new key anyway), and
// while the table is still full, new keys share one overflow bucket -- so
// neither memory nor the number of lines grows with the number of peers.
// Not thread-safe: one owner (e.g. the io thread). burst >= 1,
// interval_ns >= 1, max_keys >= 1 (checked: a bug otherwise).
class LogRateLimiter {
 public:
  LogRateLimiter(int burst, int64_t interval_ns, size_t max_keys = 4096);
  // True: log the line now; *withheld (when given) is how many lines of this
  // key were refused since the last one allowed (0 otherwise). False: the
  // line is counted and must not be logged. Times: CLOCK_MONOTONIC ns.
  bool Allow(const std::string& key, int64_t now_ns, uint64_t* withheld = nullptr);
  size_t keys() const { return buckets_.size(); }  // remembered keys, <= max_keys

 private:
  struct Bucket {
    double tokens = 0;
    int64_t refilled_ns = 0;
    uint64_t withheld = 0;
  };
  bool Take(Bucket* b, int64_t now_ns, uint64_t* withheld);
  void Refill(Bucket* b, int64_t now_ns) const;
  void ForgetFullBuckets(int64_t now_ns);

  int burst_;
  int64_t interval_ns_;
  size_t max_keys_;
  std::unordered_map<std::string, Bucket> buckets_;
  Bucket overflow_;
  int64_t last_prune_ns_ = 0;
  bool pruned_ = false;
};

}  // namespace cvbar

#define CVBAR_LOG(level, module, ...)                                  \
  do {                                                                 \
    if (::cvbar::LogEnabled(::cvbar::LogLevel::level, module))         \
      ::cvbar::LogLine(::cvbar::LogLevel::level, module, __VA_ARGS__); \
  } while (0)
