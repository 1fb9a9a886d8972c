// Swap barrier benchmark (issue 18, frame lock): how far apart the members of
// a lock group get their release on loopback. One process runs a PoseServer
// over the fake pose service; N client processes (fork, each its own
// PoseClient and clock estimate) play renderers of one group at 60 Hz: for
// frames k0 .. k0 + 199 each sleeps until its own "render done" time (the
// frame's display time t(k) minus 2 + m ms minus up to 1 ms of jitter, m the
// member's index) and calls SwapBarrier{k, deadline t(k)}. Per member and
// frame, d = (reply arrival on the member's clock, mapped to the daemon's
// with its ClockSync estimate) - release_ns; per frame the spread is
// max d - min d over the members. Prints, per N, the complete releases and
// p50 / p99 / max of the spread and of d, in microseconds.
//
//   build/bench/swap_barrier_bench [--frames 200] [--rate 60] [--members 2,4]
//
// A plain main, not Google Benchmark: one timed run with its own figures.
#include <signal.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "client/pose/pose_client.h"
#include "server/base/clock.h"
#include "server/base/log.h"
#include "server/net/pose_server.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar {
namespace {

struct Args {
  int frames = 200;
  int rate_hz = 60;
  std::vector<int> members = {2, 4};
};

struct Record {  // one member's reply to one frame, sent to the parent
  uint64_t frame;
  int64_t release_ns;
  int64_t arrival_daemon_ns;
  uint32_t arrived;
  uint32_t complete;
};

int64_t DisplayNs(uint64_t k, int rate_hz) {
  return static_cast<int64_t>(static_cast<__int128>(k) * 1'000'000'000 / rate_hz);
}

void SleepUntil(int64_t ns) {
  timespec ts{static_cast<time_t>(ns / 1'000'000'000), static_cast<long>(ns % 1'000'000'000)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
  }
}

bool WriteAll(int fd, const void* data, size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w <= 0) return false;
    p += w;
    n -= static_cast<size_t>(w);
  }
  return true;
}

std::vector<char> ReadAll(int fd) {
  std::vector<char> out;
  char buf[65536];
  for (ssize_t n; (n = ::read(fd, buf, sizeof buf)) > 0;) out.insert(out.end(), buf, buf + n);
  return out;
}

// The server process: starts, writes its port, serves until SIGTERM.
[[noreturn]] void ServeForever(int port_fd) {
  nettest::FakePoseService service;
  PoseServer::Options o;
  o.port = 0;
  PoseServer server(&service, o);
  const Status s = server.Start();
  const int port = s.ok() ? server.port() : -1;
  if (!s.ok()) std::fprintf(stderr, "swap_barrier_bench: %s\n", s.ToString().c_str());
  (void)WriteAll(port_fd, &port, sizeof port);
  ::close(port_fd);
  for (;;) ::pause();
}

// One member's frames; its records go to `out_fd`.
[[noreturn]] void Member(int port, int members, int m, uint64_t k0, const Args& a, int out_fd) {
  PoseClient client({.host = "127.0.0.1", .port = port, .client_name = "barrier-bench"});
  if (Status s = client.Connect(); !s.ok()) {
    std::fprintf(stderr, "member %d: %s\n", m, s.ToString().c_str());
    std::_Exit(1);
  }
  std::mt19937 rng(1000 + m);
  std::uniform_int_distribution<int64_t> jitter(0, 1'000'000);
  std::vector<Record> records;
  for (int i = 0; i < a.frames; ++i) {
    const uint64_t k = k0 + static_cast<uint64_t>(i);
    const int64_t t = DisplayNs(k, a.rate_hz);
    SleepUntil(client.ToClientTime(t) - (2 + m) * 1'000'000 - jitter(rng));
    const std::string group = "bench-" + std::to_string(members);
    Result<SwapBarrierResult> r = client.SwapBarrier(
        {.group = group, .frame = k, .members = static_cast<uint32_t>(members), .deadline_ns = t});
    const int64_t arrival = client.ToDaemonTime(client.NowNs());
    if (!r.ok()) {
      std::fprintf(stderr, "member %d frame %llu: %s\n", m, static_cast<unsigned long long>(k),
                   r.status().ToString().c_str());
      continue;
    }
    records.push_back({k, r->release_ns, arrival, r->arrived, r->complete ? 1u : 0u});
  }
  const bool ok = WriteAll(out_fd, records.data(), records.size() * sizeof(Record));
  std::_Exit(ok ? 0 : 1);
}

double Percentile(std::vector<int64_t> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())));
  return static_cast<double>(v[i]) / 1000.0;  // us
}

int Phase(int members, const Args& a) {
  int port_pipe[2];
  if (::pipe(port_pipe) != 0) return 1;
  const pid_t server = ::fork();
  if (server == 0) {
    ::close(port_pipe[0]);
    ServeForever(port_pipe[1]);
  }
  ::close(port_pipe[1]);
  int port = -1;
  if (::read(port_pipe[0], &port, sizeof port) != sizeof port || port <= 0) return 1;
  ::close(port_pipe[0]);
  // Frame k0 a second away: every member has connected and synced by then.
  const uint64_t k0 =
      static_cast<uint64_t>((MonotonicNowNs() + 1'000'000'000) / (1'000'000'000 / a.rate_hz) + 1);
  std::vector<pid_t> pids;
  std::vector<int> fds;
  for (int m = 0; m < members; ++m) {
    int p[2];
    if (::pipe(p) != 0) return 1;
    const pid_t pid = ::fork();
    if (pid == 0) {
      ::close(p[0]);
      Member(port, members, m, k0, a, p[1]);
    }
    ::close(p[1]);
    pids.push_back(pid);
    fds.push_back(p[0]);
  }
  std::vector<std::vector<Record>> per_member;
  for (int fd : fds) {  // a member writes once, at its end; a pipe holds 64 KiB
    const std::vector<char> bytes = ReadAll(fd);
    ::close(fd);
    std::vector<Record> r(bytes.size() / sizeof(Record));
    std::memcpy(r.data(), bytes.data(), r.size() * sizeof(Record));
    per_member.push_back(std::move(r));
  }
  int failed = 0;
  for (pid_t pid : pids) {
    int status = 0;
    ::waitpid(pid, &status, 0);
    failed += !(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  }
  ::kill(server, SIGTERM);
  ::waitpid(server, nullptr, 0);

  std::vector<int64_t> spread, delay;
  int complete = 0;
  for (int i = 0; i < a.frames; ++i) {
    const uint64_t k = k0 + static_cast<uint64_t>(i);
    std::vector<int64_t> d;
    bool all_complete = true;
    for (const auto& recs : per_member) {
      auto it =
          std::find_if(recs.begin(), recs.end(), [&](const Record& r) { return r.frame == k; });
      if (it == recs.end() || !it->complete) {
        all_complete = false;
        break;
      }
      d.push_back(it->arrival_daemon_ns - it->release_ns);
    }
    if (!all_complete) continue;
    ++complete;
    spread.push_back(*std::max_element(d.begin(), d.end()) - *std::min_element(d.begin(), d.end()));
    delay.insert(delay.end(), d.begin(), d.end());
  }
  std::printf("%7d  %4d/%-4d  %8.1f %8.1f %8.1f    %8.1f %8.1f %8.1f\n", members, complete,
              a.frames, Percentile(spread, 0.5), Percentile(spread, 0.99), Percentile(spread, 1.0),
              Percentile(delay, 0.5), Percentile(delay, 0.99), Percentile(delay, 1.0));
  return failed ? 1 : 0;
}

int Main(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const char* v = i + 1 < argc ? argv[i + 1] : nullptr;
    if (arg == "--frames" && v) {
      a.frames = std::atoi(v), ++i;
    } else if (arg == "--rate" && v) {
      a.rate_hz = std::atoi(v), ++i;
    } else if (arg == "--members" && v) {
      a.members.clear();
      for (const char* p = v; *p;) {
        a.members.push_back(std::atoi(p));
        while (*p && *p != ',') ++p;
        if (*p == ',') ++p;
      }
      ++i;
    } else {
      std::fprintf(stderr, "usage: swap_barrier_bench [--frames N] [--rate HZ] [--members 2,4]\n");
      return 2;
    }
  }
  if (a.frames < 1 || a.frames > 10000 || a.rate_hz < 1 || a.rate_hz > 1000) {
    std::fprintf(stderr, "swap_barrier_bench: --frames in [1, 10000], --rate in [1, 1000]\n");
    return 2;
  }
  for (int n : a.members)
    if (n < 1 || n > 64) {
      std::fprintf(stderr, "swap_barrier_bench: --members each in [1, 64]\n");
      return 2;
    }
  SetLogSpec("warn");
  std::printf("swap barrier on loopback, %d Hz, %d frames; microseconds\n", a.rate_hz, a.frames);
  std::printf(
      "members  complete   spread p50      p99      max    arrival-release p50   p99      max\n");
  std::fflush(stdout);  // before fork: the children must not print it again
  int rc = 0;
  for (int n : a.members) {
    rc |= Phase(n, a);
    std::fflush(stdout);
  }
  return rc;
}

}  // namespace
}  // namespace cvbar

int main(int argc, char** argv) { return cvbar::Main(argc, argv); }
