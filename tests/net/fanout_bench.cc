// Fan-out benchmark (issue 9, "Measured"): a cvbar-trackd process with
// `source.kind: poses` (8 objects at 1 kHz by default) and N subscribers on
// loopback, raw sockets read by a few epoll threads. Prints, per phase:
//   - publish -> receive latency p50 / p99 / max over all subscribers
//     (PoseFrame.t_publish_ns and the reader's receive time are both
//     CLOCK_MONOTONIC on this host);
//   - frames received and lost per subscriber (lost: gaps in PoseFrame.seq,
//     i.e. frames the server dropped for a slow reader);
//   - the daemon's CPU (utime + stime from /proc/<pid>/stat over the phase)
//     as % of one core, and per subscriber;
//   - its peak RSS (VmHWM from /proc/<pid>/status).
// Phases on one daemon: 1 subscriber (the base), 1 subscriber taking its
// frames as UDP datagrams (Subscribe.udp_port; loss from stream_seq gaps),
// N subscribers, then N plus one stalled subscriber (subscribes, never
// reads, 4 KiB SO_RCVBUF). The
// bench config raises network.write_timeout_s so the stalled client stays for
// the whole phase instead of being dropped after 2 s.
//
//   build/bench/fanout_bench [--seconds 5] [--subscribers 64] [--fps 1000]
//                            [--objects 8] [--reader-threads 2]
//                            [--trackd build/bin/cvbar-trackd]
//                            [--hostile-objects N [--hostile-name-bytes 3]]
// --hostile-objects N (issue 16 item 1) runs other phases instead: one
// subscriber alone, then the same with a hostile client beside it that
// sends one Subscribe listing N distinct names of --hostile-name-bytes bytes
// with max_rate_hz 1e-6 and then never reads (4 KiB SO_RCVBUF). It prints
// the subscriber's frames/s and latency in both, the daemon's VmRSS growth,
// and what the daemon answered the hostile client (a refusal, or nothing).
// 200000 names of 3 bytes is the 1 MiB Subscribe; 256 names of 128
// bytes is the largest filter the daemon accepts.
// The subscribers' sockets are read by --reader-threads epoll loops.
// A plain main, not Google Benchmark: one long run with its own figures.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "proto/datagram.h"
#include "proto/framing.h"
#include "server/base/clock.h"
#include "tests/integration/process_util.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

struct Args {
  double seconds = 5.0;
  int subscribers = 64;
  double fps = 1000;
  int objects = 8;
  int reader_threads = 2;  // epoll threads reading the subscribers' sockets
  std::string trackd = testing_util::BinDir() + "/cvbar-trackd";
  int hostile_objects = 0;     // > 0: the hostile-Subscribe phases instead
  int hostile_name_bytes = 3;  // each name: a distinct base-62 index, padded
};

int Dial(int port, int rcvbuf) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  if (rcvbuf > 0) setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<uint16_t>(port));
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return -1;
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  timeval tv{0, 100'000};  // recv wakes every 100 ms to see the stop flag
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  return fd;
}

bool SendSubscribe(int fd, const std::string& name, int udp_port = 0) {
  v1::Message m;
  m.mutable_subscribe()->set_client_name(name);
  m.mutable_subscribe()->set_udp_port(static_cast<uint32_t>(udp_port));
  Result<std::string> frame = EncodeFrame(m);
  return frame.ok() && send(fd, frame->data(), frame->size(), MSG_NOSIGNAL) ==
                           static_cast<ssize_t>(frame->size());
}

// The hostile client: one Subscribe with `objects` distinct names of
// `name_bytes` bytes and max_rate_hz 1e-6, then it never reads.
int HostileSubscribe(int port, int objects, int name_bytes) {
  const int fd = Dial(port, 4096);
  if (fd < 0) return -1;
  static const char kDigits[] = "0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ";
  v1::Message m;
  v1::Subscribe* sub = m.mutable_subscribe();
  sub->set_client_name("fanout-hostile");
  sub->set_max_rate_hz(1e-6);
  for (int i = 0; i < objects; ++i) {
    // Base-62 digits, least significant first, padded with '-' (not a
    // digit): distinct for distinct i.
    std::string name(static_cast<size_t>(std::max(3, name_bytes)), '-');
    for (int k = 0, v = i; k < static_cast<int>(name.size()) && (k == 0 || v > 0); ++k, v /= 62)
      name[k] = kDigits[v % 62];
    sub->add_objects(name);
  }
  std::string frame;
  AppendVarint(m.ByteSizeLong(), &frame);
  frame += m.SerializeAsString();
  std::printf("fanout_bench: hostile Subscribe of %zu bytes (%d names of %d bytes)\n", frame.size(),
              objects, name_bytes);
  for (size_t off = 0; off < frame.size();) {
    const ssize_t n = send(fd, frame.data() + off, frame.size() - off, MSG_NOSIGNAL);
    if (n <= 0) {
      close(fd);
      return -1;
    }
    off += static_cast<size_t>(n);
  }
  return fd;
}

// What the daemon sent the hostile client (read only now, at the end).
std::string HostileAnswer(int fd) {
  std::string got;
  char buf[1 << 16];
  for (;;) {
    const ssize_t n = recv(fd, buf, sizeof buf, MSG_DONTWAIT);
    if (n <= 0) break;
    got.append(buf, static_cast<size_t>(n));
  }
  FrameDecoder dec;
  dec.Feed(got.data(), got.size());
  v1::Message m;
  int frames = 0;
  for (Result<bool> r = dec.Next(&m); r.ok() && *r; r = dec.Next(&m)) {
    if (m.has_error()) return "an Error: " + m.error().message();
    frames += m.has_pose_frame() ? 1 : 0;
  }
  return "no error (subscribed; " + std::to_string(frames) + " frames readable)";
}

// One subscriber: reads frames until stop; records latencies while `record`.
struct Reader {
  std::vector<int64_t> latency_ns;
  uint64_t received = 0, lost = 0;
  std::string error;
  std::atomic<bool> subscribed{false};

  // UDP: the TCP connection reads the Hello (the daemon's UDP port and this
  // session's nonce), subscribes and stays open, for control; a loopback
  // UDP socket connected to the daemon's UDP endpoint sends the handshake
  // (renewed every lease / 5) and receives the frames, one Message each.
  void RunUdp(int port, const std::atomic<bool>& record, const std::atomic<bool>& stop) {
    const int udp = socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof a;
    timeval tv{0, 100'000};
    setsockopt(udp, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    if (udp < 0 || bind(udp, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
        getsockname(udp, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
      error = "udp socket failed";
      subscribed = true;
      return;
    }
    const int fd = Dial(port, 0);
    v1::Hello hello;
    FrameDecoder hello_dec;
    for (int i = 0; fd >= 0 && i < 50 && hello.protocol_version() == 0; ++i) {
      char b[4096];
      const ssize_t n = recv(fd, b, sizeof b, 0);
      if (n > 0) hello_dec.Feed(b, static_cast<size_t>(n));
      v1::Message m;
      Result<bool> got = hello_dec.Next(&m);
      if (got.ok() && *got && m.has_hello()) hello = m.hello();
    }
    sockaddr_in daemon = a;
    daemon.sin_port = htons(static_cast<uint16_t>(hello.udp_port()));
    const std::string handshake = UdpHandshakeDatagram(hello.udp_nonce());
    // A daemon from before the handshake (no nonce; for before/after runs
    // with --trackd) sends unasked to the Subscribe's port.
    const bool legacy = hello.udp_available() && hello.udp_nonce().empty();
    if (fd < 0 || (!legacy && hello.udp_nonce().size() != kUdpNonceBytes))
      error = "no UDP offer in the Hello";
    else if ((!legacy && connect(udp, reinterpret_cast<sockaddr*>(&daemon), sizeof daemon) != 0) ||
             !SendSubscribe(fd, "fanout-udp", ntohs(a.sin_port)))
      error = "subscribe failed";
    subscribed = true;
    std::vector<char> buf(1 << 16);
    v1::Message msg;
    uint64_t last = 0;
    const int64_t renew_ns = std::max<int64_t>(hello.udp_lease_ms() / 5, 10) * 1'000'000;
    int64_t next_handshake = 0;
    while (!stop && error.empty()) {
      if (!legacy && MonotonicNowNs() >= next_handshake) {
        send(udp, handshake.data(), handshake.size(), 0);
        next_handshake = MonotonicNowNs() + (last == 0 ? 100'000'000 : renew_ns);
      }
      const ssize_t n = recv(udp, buf.data(), buf.size(), 0);
      if (n <= 0) continue;
      const int64_t now = MonotonicNowNs();
      const bool ok =
          legacy ? msg.ParseFromArray(buf.data(), static_cast<int>(n)) && msg.has_pose_frame()
                 : ParseDaemonDatagram(std::string_view(buf.data(), static_cast<size_t>(n)),
                                       hello.udp_nonce(), &msg) == DatagramKind::kPoseFrame;
      if (!ok) continue;
      const v1::PoseFrame& f = msg.pose_frame();
      if (record) {
        ++received;
        if (last != 0 && f.stream_seq() > last + 1) lost += f.stream_seq() - last - 1;
        latency_ns.push_back(now - f.t_publish_ns());
      }
      if (last == 0) next_handshake = now + renew_ns;
      last = std::max<uint64_t>(last, f.stream_seq());
    }
    if (fd >= 0) close(fd);
    close(udp);
  }

  // TCP: connects and subscribes; Pump() then reads what has arrived.
  int fd = -1;
  FrameDecoder dec;
  uint64_t last_seq = 0;
  bool Open(int port, int id) {
    fd = Dial(port, 0);
    if (fd < 0) {
      error = "connect failed";
    } else if (!SendSubscribe(fd, "fanout-" + std::to_string(id))) {
      error = "subscribe failed";
    }
    subscribed = true;
    return error.empty();
  }
  // One recv (blocking up to the socket's 100 ms timeout, or not at all
  // when epoll said it is readable), then every whole frame in the buffer.
  void Pump(const std::atomic<bool>& record, std::vector<char>& buf) {
    v1::Message msg;
    const ssize_t n = recv(fd, buf.data(), buf.size(), MSG_DONTWAIT);
    if (n == 0) error = "server closed the connection";
    if (n <= 0) return;
    const int64_t now = MonotonicNowNs();
    dec.Feed(buf.data(), static_cast<size_t>(n));
    for (;;) {
      Result<bool> got = dec.Next(&msg);
      if (!got.ok()) {
        error = got.status().ToString();
        break;
      }
      if (!*got) break;
      if (!msg.has_pose_frame()) continue;
      const v1::PoseFrame& f = msg.pose_frame();
      if (!record) {
        last_seq = f.seq();
        continue;
      }
      ++received;
      if (last_seq != 0 && f.seq() > last_seq + 1) lost += f.seq() - last_seq - 1;
      last_seq = f.seq();
      latency_ns.push_back(now - f.t_publish_ns());
    }
  }
};

// Reads a share of the subscribers' sockets with one epoll loop, as a host
// with many clients would (a thread per socket on 2 cores would measure the
// scheduler, not the server).
void ServeReaders(std::vector<Reader*> readers, const std::atomic<bool>& record,
                  const std::atomic<bool>& stop) {
  const int ep = epoll_create1(0);
  for (size_t i = 0; i < readers.size(); ++i) {
    epoll_event e{};
    e.events = EPOLLIN;
    e.data.u64 = i;
    if (readers[i]->fd >= 0) epoll_ctl(ep, EPOLL_CTL_ADD, readers[i]->fd, &e);
  }
  std::vector<char> buf(1 << 16);
  std::vector<epoll_event> ready(readers.size() + 1);
  while (!stop) {
    const int n = epoll_wait(ep, ready.data(), static_cast<int>(ready.size()), 100);
    for (int k = 0; k < n; ++k) {
      Reader* r = readers[ready[k].data.u64];
      r->Pump(record, buf);
      if (!r->error.empty()) epoll_ctl(ep, EPOLL_CTL_DEL, r->fd, nullptr);
    }
  }
  for (Reader* r : readers)
    if (r->fd >= 0) close(r->fd);
  close(ep);
}

// The daemon under test, its output to a log file; SIGTERM when destroyed.
// (testing_util::Child does not expose the pid that /proc needs.)
struct Trackd {
  pid_t pid = -1;
  Trackd(const std::vector<std::string>& argv, const std::string& log_path) {
    std::vector<char*> a;
    for (const std::string& s : argv) a.push_back(const_cast<char*>(s.c_str()));
    a.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    if (posix_spawn(&pid, a[0], &fa, nullptr, a.data(), environ) != 0) pid = -1;
    posix_spawn_file_actions_destroy(&fa);
  }
  ~Trackd() { Stop(); }
  // SIGTERM; SIGKILL (and -1) when it has not exited 20 s later (a daemon
  // buried under work it queued, e.g. by the hostile phase).
  int Stop() {
    if (pid <= 0) return -1;
    kill(pid, SIGTERM);
    int status = 0;
    for (int i = 0; i < 200 && waitpid(pid, &status, WNOHANG) == 0; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (waitpid(pid, &status, WNOHANG) == 0) {
      std::printf("fanout_bench: the daemon did not stop within 20 s of SIGTERM; killed\n");
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      pid = -1;
      return -1;
    }
    pid = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
};

struct ProcStat {
  double cpu_s = 0;  // utime + stime
  long hwm_kb = 0, rss_kb = 0;
};

ProcStat ReadProc(int pid) {
  ProcStat p;
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string all((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
  const size_t close_paren = all.rfind(')');
  if (close_paren != std::string::npos) {
    std::istringstream rest(all.substr(close_paren + 2));
    std::vector<std::string> f;
    for (std::string s; rest >> s;) f.push_back(s);
    // Fields after the name start at 3 (state); utime is 14, stime 15.
    if (f.size() > 12)
      p.cpu_s = (std::stod(f[11]) + std::stod(f[12])) / static_cast<double>(sysconf(_SC_CLK_TCK));
  }
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmHWM:", 0) == 0) p.hwm_kb = std::atol(line.c_str() + 6);
    if (line.rfind("VmRSS:", 0) == 0) p.rss_kb = std::atol(line.c_str() + 6);
  }
  return p;
}

struct PhaseResult {
  double p50_ms = 0, p99_ms = 0, max_ms = 0;
  double cpu_percent = 0;   // of one core
  double frames_per_s = 0;  // received by the slowest subscriber
  ProcStat after;
};

PhaseResult RunPhase(const Args& args, int port, int pid, int subscribers, bool stalled,
                     const char* title, bool udp = false) {
  int stall_fd = -1;
  if (stalled) {  // subscribes, then never reads: the server's queue for it fills
    stall_fd = Dial(port, 4096);
    if (stall_fd < 0 || !SendSubscribe(stall_fd, "fanout-stalled"))
      std::fprintf(stderr, "fanout_bench: the stalled subscriber could not subscribe\n");
  }
  std::atomic<bool> record{false}, stop{false};
  std::vector<Reader> readers(subscribers);
  std::vector<std::thread> threads;
  for (int i = 0; i < subscribers; ++i)
    readers[i].latency_ns.reserve(static_cast<size_t>(args.seconds * args.fps * 1.2) + 64);
  if (udp) {
    threads.emplace_back([&] { readers[0].RunUdp(port, record, stop); });
  } else {
    for (int i = 0; i < subscribers; ++i) readers[i].Open(port, i);
    const int t_count = std::min(subscribers, args.reader_threads);
    for (int t = 0; t < t_count; ++t) {
      std::vector<Reader*> share;
      for (int i = t; i < subscribers; i += t_count) share.push_back(&readers[i]);
      threads.emplace_back([share, &record, &stop] { ServeReaders(share, record, stop); });
    }
  }
  for (Reader& r : readers)
    while (!r.subscribed) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // every stream flowing
  const ProcStat before = ReadProc(pid);
  const int64_t t0 = MonotonicNowNs();
  record = true;
  std::this_thread::sleep_for(std::chrono::duration<double>(args.seconds));
  record = false;
  const ProcStat after = ReadProc(pid);
  const double wall_s = NsToSeconds(MonotonicNowNs() - t0);
  stop = true;
  for (std::thread& t : threads) t.join();
  if (stall_fd >= 0) close(stall_fd);

  std::vector<int64_t> all;
  uint64_t rmin = UINT64_MAX, rmax = 0, lmin = UINT64_MAX, lmax = 0, ltotal = 0;
  int failed = 0;
  for (const Reader& r : readers) {
    all.insert(all.end(), r.latency_ns.begin(), r.latency_ns.end());
    rmin = std::min(rmin, r.received), rmax = std::max(rmax, r.received);
    lmin = std::min(lmin, r.lost), lmax = std::max(lmax, r.lost), ltotal += r.lost;
    if (!r.error.empty()) {
      if (failed++ == 0) std::printf("  a subscriber failed: %s\n", r.error.c_str());
    }
  }
  PhaseResult res;
  res.after = after;
  res.frames_per_s = static_cast<double>(rmin) / wall_s;
  res.cpu_percent = 100.0 * (after.cpu_s - before.cpu_s) / wall_s;
  std::sort(all.begin(), all.end());
  auto pct = [&all](double q) {
    return all.empty() ? 0.0
                       : all[std::min(all.size() - 1, static_cast<size_t>(q * all.size()))] * 1e-6;
  };
  res.p50_ms = pct(0.50), res.p99_ms = pct(0.99), res.max_ms = all.empty() ? 0 : all.back() * 1e-6;
  std::printf("== %s: %d subscriber%s%s, %d objects at %g Hz, %.1f s\n", title, subscribers,
              subscribers == 1 ? "" : "s", stalled ? " + 1 stalled" : "", args.objects, args.fps,
              wall_s);
  std::printf("  publish -> receive latency: p50 %.3f ms  p99 %.3f ms  max %.3f ms  (%zu frames)\n",
              res.p50_ms, res.p99_ms, res.max_ms, all.size());
  std::printf(
      "  frames per subscriber: received %llu..%llu (expected ~%.0f), lost %llu..%llu "
      "(total %llu)%s\n",
      static_cast<unsigned long long>(rmin), static_cast<unsigned long long>(rmax),
      wall_s * args.fps, static_cast<unsigned long long>(lmin),
      static_cast<unsigned long long>(lmax), static_cast<unsigned long long>(ltotal),
      failed ? (", " + std::to_string(failed) + " failed").c_str() : "");
  std::printf(
      "  daemon CPU: %.1f %% of a core = %.3f %% per subscriber; VmHWM %ld kB, VmRSS %ld "
      "kB\n",
      res.cpu_percent, res.cpu_percent / subscribers, after.hwm_kb, after.rss_kb);
  std::fflush(stdout);
  return res;
}

int Main(int argc, char** argv) {
  Args args;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") {
      std::printf(
          "usage: fanout_bench [--seconds 5] [--subscribers 64] [--fps 1000] [--objects 8]\n"
          "                    [--reader-threads 2] [--trackd PATH]\n"
          "                    [--hostile-objects N [--hostile-name-bytes 3]]\n"
          "Starts cvbar-trackd with a poses source and measures publish -> receive latency,\n"
          "loss, daemon CPU and memory for 1 subscriber, 1 over UDP, N, and N + 1 stalled.\n"
          "--hostile-objects N: instead, 1 subscriber alone and beside a client whose one\n"
          "Subscribe lists N names (max_rate_hz 1e-6) and which then never reads.\n");
      return 0;
    }
  }
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--seconds")
      args.seconds = std::stod(v);
    else if (k == "--subscribers")
      args.subscribers = std::stoi(v);
    else if (k == "--fps")
      args.fps = std::stod(v);
    else if (k == "--objects")
      args.objects = std::stoi(v);
    else if (k == "--reader-threads")
      args.reader_threads = std::max(1, std::stoi(v));
    else if (k == "--trackd")
      args.trackd = v;
    else if (k == "--hostile-objects")
      args.hostile_objects = std::stoi(v);
    else if (k == "--hostile-name-bytes")
      args.hostile_name_bytes = std::stoi(v);
    else {
      std::fprintf(stderr, "fanout_bench: unknown option %s\n", k.c_str());
      return 2;
    }
  }
  if (!(args.seconds > 0) || args.subscribers < 1 || args.subscribers > 1000) {
    std::fprintf(stderr, "fanout_bench: --seconds must be > 0, --subscribers in [1, 1000]\n");
    return 2;
  }
  testing_util::TempDir dir;
  const int port = testing_util::FreePort();
  {
    std::ofstream cfg(dir / "fanout.yaml");
    cfg << "source: {kind: poses, objects: " << args.objects << ", fps: " << args.fps
        << ", realtime: true}\n"
        << "network: {port: " << port << ", max_clients: " << args.subscribers + 8
        << ", write_timeout_s: " << args.seconds * 4 + 30 << "}\n"
        << "stats_interval_s: 0\n";
  }
  Trackd trackd({args.trackd, "--config", dir / "fanout.yaml", "--log-level", "warn"},
                dir / "trackd.log");
  int probe = -1;
  for (int i = 0; i < 200 && probe < 0 && trackd.pid > 0; ++i) {
    probe = Dial(port, 0);
    if (probe < 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (probe < 0) {
    std::fprintf(stderr, "fanout_bench: %s did not start listening on port %d (log: %s)\n",
                 args.trackd.c_str(), port,
                 testing_util::RunCommand("cat " + dir / "trackd.log").out.c_str());
    return 1;
  }
  close(probe);
  const int pid = trackd.pid;
  const ProcStat start = ReadProc(pid);
  std::printf("fanout_bench: cvbar-trackd pid %d, VmHWM at start %ld kB\n", pid, start.hwm_kb);
  if (args.hostile_objects > 0) {
    const PhaseResult alone = RunPhase(args, port, pid, 1, false, "one subscriber");
    const int hostile = HostileSubscribe(port, args.hostile_objects, args.hostile_name_bytes);
    if (hostile < 0) std::fprintf(stderr, "fanout_bench: the hostile client could not send\n");
    const PhaseResult beside =
        RunPhase(args, port, pid, 1, false, "one subscriber beside the hostile one");
    std::printf("== summary (hostile Subscribe: %d names of %d bytes, max_rate_hz 1e-6)\n",
                args.hostile_objects, args.hostile_name_bytes);
    std::printf("  alone:   %.0f frames/s, latency p50 %.3f ms, max %.3f ms\n", alone.frames_per_s,
                alone.p50_ms, alone.max_ms);
    std::printf("  beside:  %.0f frames/s, latency p50 %.3f ms, max %.3f ms\n", beside.frames_per_s,
                beside.p50_ms, beside.max_ms);
    std::printf("  daemon VmRSS %ld kB -> %ld kB (%+ld kB)\n", alone.after.rss_kb,
                beside.after.rss_kb, beside.after.rss_kb - alone.after.rss_kb);
    if (hostile >= 0) {
      std::printf("  the daemon sent the hostile client %s\n", HostileAnswer(hostile).c_str());
      close(hostile);
    }
    std::fflush(stdout);
    return trackd.Stop() == 0 ? 0 : 1;
  }
  const PhaseResult base = RunPhase(args, port, pid, 1, false, "base");
  const PhaseResult udp = RunPhase(args, port, pid, 1, false, "base over UDP", /*udp=*/true);
  const PhaseResult fan = RunPhase(args, port, pid, args.subscribers, false, "fan-out");
  const PhaseResult stall =
      RunPhase(args, port, pid, args.subscribers, true, "fan-out, one stalled");
  std::printf("== summary\n");
  std::printf("  one subscriber: TCP p50 %.3f / p99 %.3f ms, UDP p50 %.3f / p99 %.3f ms\n",
              base.p50_ms, base.p99_ms, udp.p50_ms, udp.p99_ms);
  std::printf(
      "  p99 %.3f ms with %d subscribers (target < 1 ms); %.3f ms with one stalled "
      "(%+.1f %%, target within 10 %%)\n",
      fan.p99_ms, args.subscribers, stall.p99_ms,
      fan.p99_ms > 0 ? 100.0 * (stall.p99_ms - fan.p99_ms) / fan.p99_ms : 0.0);
  std::printf(
      "  daemon CPU per extra subscriber: %.3f %% of a core ((%.1f - %.1f) / %d)\n",
      args.subscribers > 1 ? (fan.cpu_percent - base.cpu_percent) / (args.subscribers - 1) : 0.0,
      fan.cpu_percent, base.cpu_percent, args.subscribers - 1);
  std::printf("  daemon VmHWM: %ld kB before the stalled phase, %ld kB after\n", fan.after.hwm_kb,
              stall.after.hwm_kb);
  return trackd.Stop() == 0 ? 0 : 1;  // exit status 0: a clean SIGTERM shutdown
}

}  // namespace
}  // namespace cvbar

int main(int argc, char** argv) { return cvbar::Main(argc, argv); }
