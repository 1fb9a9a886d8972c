// cvbar-pose: command-line client of cvbar-trackd's pose service, for
// scripts and people. Human-readable output by default; --json prints one
// JSON object per line. Exit status: 0 success, 1 the command failed (no
// server, unknown object, server error), 2 bad usage.
#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "client/pose/pose_client.h"
#include "server/base/json.h"
#include "server/base/log.h"
#include "server/base/pose_json.h"

namespace cvbar {
namespace {

constexpr const char kUsage[] =
    "usage: cvbar-pose [--connect HOST:PORT] [--timeout MS] [--log-level SPEC] COMMAND [ARGS]\n"
    "\n"
    "Queries cvbar-trackd's pose service (default 127.0.0.1:7700).\n"
    "\n"
    "commands:\n"
    "  list [--json]                  tracked objects: name, kind, degrees of freedom\n"
    "  get NAME [--json] [--at NS]    pose of one object (latest, or at CLOCK_MONOTONIC ns)\n"
    "  watch [--count N] [--json]     stream PoseFrames (N frames; 0 = until interrupted)\n"
    "  stats [--json]                 daemon figures (rates Hz, latencies ms, counters)\n"
    "  world [--json]                 world model (scene graph) snapshot\n"
    "  teach --camera I --rect X,Y,W,H --marker NAME [--json]\n"
    "                                 teach a marker colour from an image rectangle\n"
    "\n"
    "options:\n"
    "  --connect HOST:PORT  server address (default 127.0.0.1:7700)\n"
    "  --timeout MS         connect and query timeout (default 2000)\n"
    "  --log-level SPEC     e.g. debug or info,net=debug (also CVBAR_LOG)\n"
    "  --json               one JSON object per line; metres, (w,x,y,z), ns\n"
    "  -h, --help           this text\n"
    "\n"
    "exit status: 0 ok, 1 the command failed, 2 bad usage\n";

struct Args {
  std::string host = "127.0.0.1";
  int port = 7700;
  int timeout_ms = 2000;
  std::string command;
  std::vector<std::string> positional;
  std::map<std::string, std::string> options;  // "--at" -> "123"
  std::set<std::string> flags;                 // "--json"
  // Command values, validated before connecting:
  bool json = false;
  std::optional<int64_t> at_ns;  // get --at
  int count = 0;                 // watch --count
  TeachRequest teach;            // teach --camera --rect --marker
};

int UsageError(const std::string& message) {
  std::fprintf(stderr, "cvbar-pose: %s\n(see cvbar-pose --help)\n", message.c_str());
  return 2;
}

int Fail(const std::string& command, const Status& status) {
  if (command.empty())
    std::fprintf(stderr, "cvbar-pose: %s\n", status.message().c_str());
  else
    std::fprintf(stderr, "cvbar-pose: %s: %s\n", command.c_str(), status.message().c_str());
  return 1;
}

bool ParseInt64(const std::string& s, int64_t* out) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (errno != 0 || *end != '\0') return false;
  *out = v;
  return true;
}

bool ParseInt(const std::string& s, int lo, int hi, int* out) {
  int64_t v;
  if (!ParseInt64(s, &v) || v < lo || v > hi) return false;
  *out = static_cast<int>(v);
  return true;
}

// "host:port", "[::1]:7700".
bool ParseHostPort(const std::string& s, std::string* host, int* port) {
  const size_t colon = s.rfind(':');
  if (colon == std::string::npos || colon == 0) return false;
  std::string h = s.substr(0, colon);
  if (h.size() >= 2 && h.front() == '[' && h.back() == ']') h = h.substr(1, h.size() - 2);
  if (h.empty() || !ParseInt(s.substr(colon + 1), 1, 65535, port)) return false;
  *host = h;
  return true;
}

// Splits argv into global options, the command, its positional arguments and
// its options. Options may come before or after the command.
std::optional<int> ParseArgs(int argc, char** argv, Args* a) {
  static const std::set<std::string> kValued = {
      "--connect", "--timeout", "--log-level", "--at", "--count", "--camera", "--rect", "--marker"};
  static const std::set<std::string> kFlags = {"--json", "--help", "-h"};
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg.size() > 1 && arg[0] == '-') {
      std::string value;
      bool has_value = false;
      if (const size_t eq = arg.find('='); arg.rfind("--", 0) == 0 && eq != std::string::npos) {
        value = arg.substr(eq + 1);
        arg = arg.substr(0, eq);
        has_value = true;
      }
      if (kFlags.count(arg)) {
        if (has_value) return UsageError(arg + ": takes no value");
        a->flags.insert(arg == "-h" ? "--help" : arg);
      } else if (kValued.count(arg)) {
        if (!has_value) {
          if (i + 1 >= argc) return UsageError(arg + ": missing value");
          value = argv[++i];
        }
        a->options[arg] = value;
      } else {
        return UsageError("unknown option " + arg);
      }
    } else if (a->command.empty()) {
      a->command = arg;
    } else {
      a->positional.push_back(arg);
    }
  }
  if (a->flags.count("--help")) {
    std::fputs(kUsage, stdout);
    return 0;
  }
  if (auto it = a->options.find("--connect"); it != a->options.end()) {
    if (!ParseHostPort(it->second, &a->host, &a->port))
      return UsageError("--connect: expected HOST:PORT, got '" + it->second + "'");
    a->options.erase(it);
  }
  if (auto it = a->options.find("--timeout"); it != a->options.end()) {
    if (!ParseInt(it->second, 1, 3600 * 1000, &a->timeout_ms))
      return UsageError("--timeout: expected milliseconds in [1, 3600000], got '" + it->second +
                        "'");
    a->options.erase(it);
  }
  if (auto it = a->options.find("--log-level"); it != a->options.end()) {
    if (!SetLogSpec(it->second))
      return UsageError("--log-level: invalid spec '" + it->second + "'");
    a->options.erase(it);
  }
  if (a->command.empty()) return UsageError("missing command");
  return std::nullopt;
}

// Rejects options the command does not take.
std::optional<int> Allow(const Args& a, const std::set<std::string>& allowed, size_t positional) {
  for (const auto& [k, v] : a.options)
    if (!allowed.count(k)) return UsageError(a.command + ": unknown option " + k);
  for (const auto& f : a.flags)
    if (!allowed.count(f)) return UsageError(a.command + ": unknown option " + f);
  if (a.positional.size() != positional)
    return UsageError(a.command + ": expected " + std::to_string(positional) + " argument" +
                      (positional == 1 ? "" : "s") + ", got " +
                      std::to_string(a.positional.size()));
  return std::nullopt;
}

// Checks the command's options and arguments and parses their values into
// *a, so that usage errors show before any connection is made.
std::optional<int> Validate(Args* a) {
  static const std::map<std::string, std::pair<std::set<std::string>, size_t>> kSyntax = {
      {"list", {{"--json"}, 0}},
      {"get", {{"--json", "--at"}, 1}},
      {"watch", {{"--json", "--count"}, 0}},
      {"stats", {{"--json"}, 0}},
      {"world", {{"--json"}, 0}},
      {"teach", {{"--json", "--camera", "--rect", "--marker"}, 0}}};
  auto syntax = kSyntax.find(a->command);
  if (syntax == kSyntax.end()) return UsageError("unknown command '" + a->command + "'");
  if (auto e = Allow(*a, syntax->second.first, syntax->second.second)) return e;
  a->json = a->flags.count("--json") > 0;
  auto value = [&](const char* k) -> const std::string* {
    auto it = a->options.find(k);
    return it == a->options.end() ? nullptr : &it->second;
  };
  if (const std::string* at = value("--at")) {
    int64_t v;
    if (!ParseInt64(*at, &v))
      return UsageError("get: --at: expected nanoseconds, got '" + *at + "'");
    a->at_ns = v;
  }
  if (const std::string* count = value("--count")) {
    if (!ParseInt(*count, 0, 1 << 30, &a->count))
      return UsageError("watch: --count: expected a frame count >= 0, got '" + *count + "'");
  }
  if (a->command == "teach") {
    const std::string* camera = value("--camera");
    const std::string* rect = value("--rect");
    const std::string* marker = value("--marker");
    if (!camera || !rect || !marker)
      return UsageError("teach: needs --camera, --rect and --marker");
    TeachRequest& req = a->teach;
    if (!ParseInt(*camera, 0, 1024, &req.camera))
      return UsageError("teach: --camera: expected a camera index, got '" + *camera + "'");
    int v[4];
    size_t pos = 0;
    bool ok = true;
    for (int i = 0; i < 4 && ok; ++i) {
      const bool last = i == 3;
      const size_t comma = rect->find(',', pos);
      if (last != (comma == std::string::npos)) {
        ok = false;
      } else {
        ok = ParseInt(rect->substr(pos, last ? std::string::npos : comma - pos), i < 2 ? 0 : 1,
                      1 << 20, &v[i]);
        pos = comma + 1;
      }
    }
    if (!ok)
      return UsageError("teach: --rect: expected X,Y,W,H pixels (W, H >= 1), got '" + *rect + "'");
    req.x = v[0];
    req.y = v[1];
    req.width = v[2];
    req.height = v[3];
    req.marker = *marker;
    if (req.marker.empty()) return UsageError("teach: --marker: must not be empty");
  }
  return std::nullopt;
}

void PrintLine(const JsonWriter& w) {
  std::fputs(w.str().c_str(), stdout);
  std::fputc('\n', stdout);
  std::fflush(stdout);
}

std::string Vec(const Eigen::Vector3d& v) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "[%.6f, %.6f, %.6f]", v.x() + 0.0, v.y() + 0.0,
                v.z() + 0.0);  // no -0
  return buf;
}

std::string Quat(const Eigen::Quaterniond& q) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "[%.6f, %.6f, %.6f, %.6f]", q.w() + 0.0, q.x() + 0.0, q.y() + 0.0,
                q.z() + 0.0);
  return buf;
}

std::string Figure(double v) {
  char buf[64];
  if (std::isfinite(v) && v == std::trunc(v) && std::fabs(v) < 1e15) {
    std::snprintf(buf, sizeof buf, "%.0f", v);
  } else {
    std::snprintf(buf, sizeof buf, "%.6g", v);
  }
  return buf;
}

int RunList(PoseClient& c, const Args& a) {
  Result<std::vector<ObjectInfo>> r = c.ListObjects();
  if (!r.ok()) return Fail("list", r.status());
  for (const ObjectInfo& o : *r) {
    if (a.json) {
      JsonWriter w;
      w.BeginObject().Key("name").String(o.name).Key("kind").String(o.kind).Key("dof").Int(o.dof);
      PrintLine(w.EndObject());
    } else {
      std::printf("%-20s %-8s %d dof\n", o.name.c_str(), o.kind.c_str(), o.dof);
    }
  }
  return 0;
}

int RunGet(PoseClient& c, const Args& a) {
  Result<ObjectPose> r = c.GetPose(a.positional[0], a.at_ns);
  if (!r.ok()) return Fail("get", r.status());
  const ObjectPose& p = *r;
  if (a.json) {
    JsonWriter w;
    WriteObjectPoseJson(w, p);
    PrintLine(w);
    return 0;
  }
  if (p.tracked)
    std::printf("%s: tracked, %d dof\n", p.name.c_str(), p.dof);
  else
    std::printf("%s: stale for %.3f s, %d dof\n", p.name.c_str(), p.stale_age_s, p.dof);
  std::printf("  position_in_world      %s m\n", Vec(p.position_in_world).c_str());
  if (p.dof == 6)
    std::printf("  world_from_object      %s (w,x,y,z)\n", Quat(p.world_from_object).c_str());
  std::printf("  velocity_in_world      %s m/s\n", Vec(p.velocity_in_world).c_str());
  std::printf("  raw_position_in_world  %s m\n", Vec(p.raw_position_in_world).c_str());
  return 0;
}

int RunWatch(PoseClient& c, const Args& a) {
  const int count = a.count;
  if (Status s = c.Subscribe(); !s.ok()) return Fail("watch", s);
  const bool json = a.json;
  for (int n = 0; count == 0 || n < count;) {
    Result<PoseFrame> r = c.NextFrame(1000);
    if (!r.ok()) {
      if (r.status().code() == StatusCode::kDeadlineExceeded) continue;  // tracker idle
      return Fail("watch", r.status());
    }
    ++n;
    const PoseFrame& f = *r;
    if (json) {
      JsonWriter w;
      WritePoseFrameJson(w, f);
      PrintLine(w);
      continue;
    }
    std::printf("seq %" PRIu64 "  t_capture %" PRId64 " ns", f.seq, f.t_capture_ns);
    for (const auto& o : f.objects) {
      std::printf("  %s %s", o.name.c_str(), Vec(o.position_in_world).c_str());
      if (!o.tracked) std::printf(" (stale %.3f s)", o.stale_age_s);
    }
    std::printf("\n");
    std::fflush(stdout);
  }
  return 0;
}

int RunStats(PoseClient& c, const Args& a) {
  Result<Stats> r = c.GetStats();
  if (!r.ok()) return Fail("stats", r.status());
  if (a.json) {
    JsonWriter w;
    w.BeginObject().Key("values").BeginObject();
    for (const auto& [k, v] : r->values) w.Key(k).Number(v);
    PrintLine(w.EndObject().EndObject());
    return 0;
  }
  for (const auto& [k, v] : r->values) std::printf("%s %s\n", k.c_str(), Figure(v).c_str());
  return 0;
}

int RunWorld(PoseClient& c, const Args& a) {
  Result<WorldSnapshot> r = c.GetWorld();
  if (!r.ok()) return Fail("world", r.status());
  if (a.json) {
    JsonWriter w;
    w.BeginObject().Key("version").Uint(r->version).Key("nodes").BeginArray();
    for (const WorldNode& n : r->nodes) {
      w.BeginObject();
      w.Key("name").String(n.name).Key("kind").String(n.kind).Key("parent").String(n.parent);
      w.Key("tracked_object").String(n.tracked_object);
      w.Key("mesh").String(n.mesh).Key("material").String(n.material);
      w.Key("position_in_parent").Vec3(n.position_in_parent);
      w.Key("parent_from_node").Quat(n.parent_from_node);
      w.Key("position_in_world").Vec3(n.position_in_world);
      w.Key("world_from_node").Quat(n.world_from_node);
      w.EndObject();
    }
    PrintLine(w.EndArray().EndObject());
    return 0;
  }
  std::printf("world version %" PRIu64 ", %zu nodes\n", r->version, r->nodes.size());
  for (const WorldNode& n : r->nodes) {
    std::printf("  %s (%s) parent %s", n.name.c_str(), n.kind.c_str(),
                n.parent.empty() ? "<world>" : n.parent.c_str());
    if (!n.tracked_object.empty()) std::printf(", tracks %s", n.tracked_object.c_str());
    if (!n.mesh.empty()) std::printf(", mesh %s", n.mesh.c_str());
    std::printf(", position_in_world %s m\n", Vec(n.position_in_world).c_str());
  }
  return 0;
}

int RunTeach(PoseClient& c, const Args& a) {
  Result<TeachResult> r = c.Teach(a.teach);
  if (!r.ok()) return Fail("teach", r.status());
  if (a.json) {
    JsonWriter w;
    w.BeginObject().Key("marker").String(r->marker);
    w.Key("hue_min").Double(r->hue_min, "%.3f").Key("hue_max").Double(r->hue_max, "%.3f");
    w.Key("sat_min").Double(r->sat_min, "%.3f").Key("val_min").Double(r->val_min, "%.3f");
    PrintLine(w.EndObject());
    return 0;
  }
  std::printf("marker %s: hue [%.1f, %.1f], saturation >= %.1f, value >= %.1f\n", r->marker.c_str(),
              r->hue_min, r->hue_max, r->sat_min, r->val_min);
  return 0;
}

int PoseMain(int argc, char** argv) {
  SetLogSpec("warn");  // a CLI stays quiet unless asked (CVBAR_LOG, --log-level)
  InitLogFromEnv();
  Args a;
  if (std::optional<int> exit = ParseArgs(argc, argv, &a)) return *exit;
  if (std::optional<int> exit = Validate(&a)) return *exit;
  using Command = int (*)(PoseClient&, const Args&);
  static const std::map<std::string, Command> kCommands = {
      {"list", RunList},   {"get", RunGet},     {"watch", RunWatch},
      {"stats", RunStats}, {"world", RunWorld}, {"teach", RunTeach}};
  const Command run = kCommands.at(a.command);

  PoseClient client({.host = a.host,
                     .port = a.port,
                     .client_name = "cvbar-pose",
                     .connect_timeout_ms = a.timeout_ms,
                     .query_timeout_ms = a.timeout_ms});
  if (Status s = client.Connect(); !s.ok()) return Fail("", s);
  return run(client, a);
}

}  // namespace
}  // namespace cvbar

int main(int argc, char** argv) { return cvbar::PoseMain(argc, argv); }
