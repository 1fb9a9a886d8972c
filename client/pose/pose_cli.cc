#include "client/pose/pose_cli.h"

#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "client/pose/pose_client.h"
#include "server/base/cli.h"
#include "server/base/json.h"
#include "server/base/log.h"
#include "server/base/pose_json.h"

namespace cvbar {
namespace {

// Everything the command line sets; the defaults are cvbar-pose's defaults.
struct Args {
  cli::HostPort connect{"127.0.0.1", 7700};
  int timeout_ms = 2000;  // connect and query timeout
  bool json = false;
  std::string command;
  std::string name;                  // get NAME
  std::optional<int64_t> at_ns;      // get --at, CLOCK_MONOTONIC ns
  int count = 0;                     // watch --count; 0 = until interrupted
  double rate_hz = 0;                // watch --rate; 0 = every frame
  std::vector<std::string> objects;  // watch --objects
  bool udp = false;                  // watch --udp
  bool by_id = false;                // watch --by-id
  TeachRequest teach;                // teach --camera --rect --marker
  std::string token_file;            // --token-file; empty: CVBAR_TOKEN
  std::string key, value;            // set KEY VALUE

  // Names the wrong option ("--timeout: must be in [1, 3600000] ms").
  Status Check() const {
    if (timeout_ms < 1 || timeout_ms > 3600 * 1000)
      return InvalidArgument("--timeout: must be in [1, 3600000] ms");
    if (count < 0) return InvalidArgument("--count: must be >= 0");
    if (rate_hz < 0) return InvalidArgument("--rate: must be >= 0 Hz (0: every frame)");
    if (command == "teach") {
      if (teach.camera < 0 || teach.camera > 1024)
        return InvalidArgument("--camera: must be in [0, 1024]");
      if (teach.marker.empty()) return InvalidArgument("--marker: must not be empty");
    }
    return OkStatus();
  }
};

// "a,b" -> {"a", "b"}; an empty name is an error naming the option.
Status ParseNames(const std::string& text, std::vector<std::string>* out) {
  out->clear();
  size_t start = 0;
  for (;;) {
    const size_t comma = text.find(',', start);
    const std::string name = text.substr(start, comma == std::string::npos ? comma : comma - start);
    if (name.empty()) return InvalidArgument("--objects: empty object name in '" + text + "'");
    out->push_back(name);
    if (comma == std::string::npos) return OkStatus();
    start = comma + 1;
  }
}

cli::CommandLine PoseCommandLine(Args* a) {
  cli::CommandLine cl("cvbar-pose",
                      "Queries cvbar-trackd's pose service (default 127.0.0.1:7700).");
  cl.options()
      .Value("connect", &a->connect, "HOST:PORT", "server address (default 127.0.0.1:7700)")
      .Value("timeout", &a->timeout_ms, "MS", "connect and query timeout (default 2000)")
      .Flag("json", &a->json, "one JSON object per line; metres, (w,x,y,z), ns")
      .Value("token-file", &a->token_file, "FILE",
             "access token: the first token in FILE (default: $CVBAR_TOKEN)")
      .Value("log-level", "SPEC", "e.g. debug or info,net=debug (also CVBAR_LOG)",
             cli::ParseLogLevel);
  cl.AddCommand("list", "tracked objects: name, kind, degrees of freedom");
  cl.AddCommand("get", "pose of one object (latest, or at a time)")
      .Arg("NAME", &a->name)
      .Value("at", &a->at_ns, "NS", "pose at this CLOCK_MONOTONIC time, ns");
  cl.AddCommand("watch", "stream PoseFrames")
      .Value("count", &a->count, "N", "frames to print (default 0: until interrupted)")
      .Value("rate", &a->rate_hz, "HZ", "at most HZ frames/s, newest wins (default 0: all)")
      .Value("objects", "A,B", "only these objects (default: all)",
             [a](const std::string& text) { return ParseNames(text, &a->objects); })
      .Flag("udp", &a->udp, "frames as UDP datagrams (TCP if none arrive within 1 s)")
      .Flag("by-id", &a->by_id, "compact frames: object ids on the wire, names resolved here");
  cl.AddCommand("clock", "the daemon's clock: offset, uncertainty, round trip, samples");
  cl.AddCommand("stats", "daemon figures (rates Hz, latencies ms, counters)");
  cl.AddCommand("world", "world model (scene graph) snapshot");
  cl.AddCommand("teach", "teach a marker colour from an image rectangle")
      .Value("camera", &a->teach.camera, "I", "camera index")
      .Required()
      .Value("rect", "X,Y,W,H", "image rectangle, pixels",
             [a](const std::string& text) {
               cli::Rect r;
               CVBAR_RETURN_IF_ERROR(cli::ParseValue(text, &r));
               a->teach.x = r.x;
               a->teach.y = r.y;
               a->teach.width = r.width;
               a->teach.height = r.height;
               return OkStatus();
             })
      .Required()
      .Value("marker", &a->teach.marker, "NAME", "marker to teach")
      .Required();
  cl.AddCommand("set", "set a run-time tracking parameter (control token; not saved)")
      .Arg("KEY", &a->key)
      .Arg("VALUE", &a->value);
  cl.AddCommand("params", "run-time tracking parameters: key, value, meaning");
  return cl;
}

int Fail(const std::string& command, const Status& status) {
  if (command.empty())
    std::fprintf(stderr, "cvbar-pose: %s\n", status.message().c_str());
  else
    std::fprintf(stderr, "cvbar-pose: %s: %s\n", command.c_str(), status.message().c_str());
  return 1;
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
  Result<ObjectPose> r = c.GetPose(a.name, a.at_ns);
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
  std::printf("  position_in_world      %s m\n", Vec(p.world_from_object.translation).c_str());
  if (p.dof == 6)
    std::printf("  world_from_object      %s (w,x,y,z)\n",
                Quat(p.world_from_object.rotation).c_str());
  std::printf("  velocity_in_world      %s m/s\n", Vec(p.velocity_in_world).c_str());
  std::printf("  raw_position_in_world  %s m\n", Vec(p.raw_world_from_object.translation).c_str());
  if (p.dof == 6)
    std::printf("  angular_velocity       %s rad/s\n", Vec(p.angular_velocity_in_world).c_str());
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
      std::printf("  %s %s", o.name.c_str(), Vec(o.world_from_object.translation).c_str());
      if (!o.tracked) std::printf(" (stale %.3f s)", o.stale_age_s);
    }
    std::printf("\n");
    std::fflush(stdout);
  }
  if (a.udp) {
    const PoseClient::StreamStats s = c.stream_stats();
    std::fprintf(stderr,
                 "cvbar-pose: watch: %" PRIu64 " frames (%" PRIu64 " by UDP), %" PRIu64
                 " lost, %" PRIu64 " late, %" PRIu64 " resynced, %" PRIu64 " rejected%s\n",
                 s.frames_received, s.udp_datagrams, s.frames_lost, s.frames_stale,
                 s.frames_resynced, s.udp_rejected, s.udp_fallbacks ? ", fell back to TCP" : "");
  }
  return 0;
}

// Offset and uncertainty from the exchanges Connect() ran (NTP-style).
int RunClock(PoseClient& c, const Args& a) {
  const ClockEstimate e = c.clock();
  if (!e.valid()) return Fail("clock", FailedPrecondition("the server answered no clock exchange"));
  if (a.json) {
    JsonWriter w;
    w.BeginObject().Key("offset_ns").Int(e.offset_ns).Key("uncertainty_ns").Int(e.uncertainty_ns);
    w.Key("rtt_ns").Int(e.rtt_ns).Key("samples").Int(e.samples);
    PrintLine(w.EndObject());
    return 0;
  }
  std::printf("offset       %+.6f ms (daemon = client + offset)\n", e.offset_ns * 1e-6);
  std::printf("uncertainty  %.6f ms\n", e.uncertainty_ns * 1e-6);
  std::printf("rtt          %.6f ms\n", e.rtt_ns * 1e-6);
  std::printf("samples      %d\n", e.samples);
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
      w.Key("position_in_parent").Vec3(n.parent_from_node.translation);
      w.Key("parent_from_node").Quat(n.parent_from_node.rotation);
      w.Key("position_in_world").Vec3(n.world_from_node.translation);
      w.Key("world_from_node").Quat(n.world_from_node.rotation);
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
    std::printf(", position_in_world %s m\n", Vec(n.world_from_node.translation).c_str());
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

int RunSet(PoseClient& c, const Args& a) {
  Result<Parameter> r = c.SetParameter(a.key, a.value);
  if (!r.ok()) return Fail("set", r.status());
  if (a.json) {
    JsonWriter w;
    w.BeginObject().Key("key").String(r->key).Key("value").String(r->value);
    PrintLine(w.EndObject());
    return 0;
  }
  std::printf("%s = %s\n", r->key.c_str(), r->value.c_str());
  return 0;
}

int RunParams(PoseClient& c, const Args& a) {
  Result<std::vector<Parameter>> r = c.ListParameters();
  if (!r.ok()) return Fail("params", r.status());
  for (const Parameter& p : *r) {
    if (a.json) {
      JsonWriter w;
      w.BeginObject().Key("key").String(p.key).Key("value").String(p.value);
      PrintLine(w.Key("help").String(p.help).EndObject());
    } else {
      std::printf("%-48s %-12s %s\n", p.key.c_str(), p.value.c_str(), p.help.c_str());
    }
  }
  return 0;
}

}  // namespace

int PoseCliMain(int argc, const char* const* argv) {
  SetLogSpec("warn");  // a CLI stays quiet unless asked (CVBAR_LOG, --log-level)
  InitLogFromEnv();
  Args a;
  const cli::CommandLine cl = PoseCommandLine(&a);
  if (std::optional<int> exit = cl.ParseOrExit(argc, argv, &a.command)) return *exit;
  if (Status s = a.Check(); !s.ok()) return cl.UsageError(s);
  using Command = int (*)(PoseClient&, const Args&);
  static const std::map<std::string, Command> kCommands = {
      {"list", RunList},   {"get", RunGet},     {"watch", RunWatch},
      {"stats", RunStats}, {"world", RunWorld}, {"teach", RunTeach},
      {"clock", RunClock}, {"set", RunSet},     {"params", RunParams}};
  const Command run = kCommands.at(a.command);
  Result<std::string> token = ReadClientToken(a.token_file);
  if (!token.ok())
    return cl.UsageError(InvalidArgument("--token-file: " + token.status().message()));

  PoseClient client({.host = a.connect.host,
                     .port = a.connect.port,
                     .client_name = "cvbar-pose",
                     .connect_timeout_ms = a.timeout_ms,
                     .query_timeout_ms = a.timeout_ms,
                     .token = *token,
                     .max_rate_hz = a.rate_hz,
                     .objects = a.objects,
                     .by_id = a.by_id,
                     .udp = a.udp});
  if (Status s = client.Connect(); !s.ok()) return Fail("", s);
  return run(client, a);
}

}  // namespace cvbar
