// Runs the built cvbar-pose binary ($CVBAR_BIN_DIR, else ../bin next to this
// test) against an in-process PoseServer with a fake service.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <variant>
#include <vector>

#include "server/net/pose_server.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar {
namespace {

using nettest::FakePoseService;
using nettest::MakeFrame;

// ---- a strict little JSON parser (RFC 8259 subset: no surrogate pairs) ----
struct Json;
using JsonArray = std::vector<Json>;
using JsonObject = std::map<std::string, Json>;
struct Json {
  std::variant<std::nullptr_t, bool, double, std::string, JsonArray, JsonObject> v;
  const Json& operator[](const std::string& k) const { return std::get<JsonObject>(v).at(k); }
  const Json& operator[](size_t i) const { return std::get<JsonArray>(v).at(i); }
  double num() const { return std::get<double>(v); }
  const std::string& str() const { return std::get<std::string>(v); }
  bool boolean() const { return std::get<bool>(v); }
  size_t size() const {
    if (auto* a = std::get_if<JsonArray>(&v)) return a->size();
    return std::get<JsonObject>(v).size();
  }
};

class JsonParser {
 public:
  explicit JsonParser(const std::string& s) : s_(s) {}
  // Whole input must be one value (whitespace around allowed).
  std::optional<Json> Parse() {
    Json j;
    if (!Value(&j)) return std::nullopt;
    Ws();
    if (i_ != s_.size()) return std::nullopt;
    return j;
  }

 private:
  void Ws() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\t' || s_[i_] == '\n' || s_[i_] == '\r'))
      ++i_;
  }
  bool Lit(const char* w) {
    const size_t n = std::strlen(w);
    if (s_.compare(i_, n, w) != 0) return false;
    i_ += n;
    return true;
  }
  bool Value(Json* out) {
    Ws();
    if (i_ >= s_.size()) return false;
    const char c = s_[i_];
    if (c == '{') return Object(out);
    if (c == '[') return Array(out);
    if (c == '"') {
      std::string str;
      if (!String(&str)) return false;
      out->v = std::move(str);
      return true;
    }
    if (Lit("true")) return out->v = true, true;
    if (Lit("false")) return out->v = false, true;
    if (Lit("null")) return out->v = nullptr, true;
    return Number(out);
  }
  bool Number(Json* out) {
    const size_t start = i_;
    if (i_ < s_.size() && s_[i_] == '-') ++i_;
    if (i_ >= s_.size() || !std::isdigit(static_cast<unsigned char>(s_[i_]))) return false;
    if (s_[i_] == '0')
      ++i_;
    else
      while (i_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[i_]))) ++i_;
    if (i_ < s_.size() && s_[i_] == '.') {
      ++i_;
      if (i_ >= s_.size() || !std::isdigit(static_cast<unsigned char>(s_[i_]))) return false;
      while (i_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[i_]))) ++i_;
    }
    if (i_ < s_.size() && (s_[i_] == 'e' || s_[i_] == 'E')) {
      ++i_;
      if (i_ < s_.size() && (s_[i_] == '+' || s_[i_] == '-')) ++i_;
      if (i_ >= s_.size() || !std::isdigit(static_cast<unsigned char>(s_[i_]))) return false;
      while (i_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[i_]))) ++i_;
    }
    out->v = std::strtod(s_.substr(start, i_ - start).c_str(), nullptr);
    return true;
  }
  bool String(std::string* out) {
    ++i_;  // opening quote
    while (i_ < s_.size()) {
      const char c = s_[i_++];
      if (c == '"') return true;
      if (static_cast<unsigned char>(c) < 0x20) return false;
      if (c != '\\') {
        out->push_back(c);
        continue;
      }
      if (i_ >= s_.size()) return false;
      const char e = s_[i_++];
      switch (e) {
        case '"':
        case '\\':
        case '/':
          out->push_back(e);
          break;
        case 'n':
          out->push_back('\n');
          break;
        case 't':
          out->push_back('\t');
          break;
        case 'r':
          out->push_back('\r');
          break;
        case 'b':
          out->push_back('\b');
          break;
        case 'f':
          out->push_back('\f');
          break;
        case 'u': {
          if (i_ + 4 > s_.size()) return false;
          for (int k = 0; k < 4; ++k)
            if (!std::isxdigit(static_cast<unsigned char>(s_[i_ + k]))) return false;
          out->push_back(static_cast<char>(std::stoi(s_.substr(i_, 4), nullptr, 16)));
          i_ += 4;
          break;
        }
        default:
          return false;
      }
    }
    return false;
  }
  bool Array(Json* out) {
    ++i_;
    JsonArray a;
    Ws();
    if (i_ < s_.size() && s_[i_] == ']') return ++i_, out->v = std::move(a), true;
    for (;;) {
      Json e;
      if (!Value(&e)) return false;
      a.push_back(std::move(e));
      Ws();
      if (i_ >= s_.size()) return false;
      if (s_[i_] == ',') {
        ++i_;
        continue;
      }
      if (s_[i_] == ']') {
        ++i_;
        break;
      }
      return false;
    }
    out->v = std::move(a);
    return true;
  }
  bool Object(Json* out) {
    ++i_;
    JsonObject o;
    Ws();
    if (i_ < s_.size() && s_[i_] == '}') return ++i_, out->v = std::move(o), true;
    for (;;) {
      Ws();
      std::string key;
      if (i_ >= s_.size() || s_[i_] != '"' || !String(&key)) return false;
      Ws();
      if (i_ >= s_.size() || s_[i_++] != ':') return false;
      Json e;
      if (!Value(&e)) return false;
      if (!o.emplace(key, std::move(e)).second) return false;  // duplicate key
      Ws();
      if (i_ >= s_.size()) return false;
      if (s_[i_] == ',') {
        ++i_;
        continue;
      }
      if (s_[i_] == '}') {
        ++i_;
        break;
      }
      return false;
    }
    out->v = std::move(o);
    return true;
  }
  const std::string& s_;
  size_t i_ = 0;
};

std::vector<std::string> Lines(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

TEST(JsonParserSelfTest, AcceptsValidRejectsInvalid) {
  EXPECT_TRUE(JsonParser(R"({"a":[1,2.5,-3e2],"b":"x\"y","c":null,"d":true})").Parse());
  EXPECT_FALSE(JsonParser(R"({"a":1,})").Parse());
  EXPECT_FALSE(JsonParser(R"({"a":nan})").Parse());
  EXPECT_FALSE(JsonParser(R"({"a":1}{"b":2})").Parse());
  EXPECT_FALSE(JsonParser(R"({"a":01})").Parse());
}

// ---- running the binary ----
std::string BinDir() {
  if (const char* d = std::getenv("CVBAR_BIN_DIR")) return d;
  return (std::filesystem::read_symlink("/proc/self/exe").parent_path().parent_path() / "bin")
      .string();
}

struct CliRun {
  int exit_code = -1;
  std::string out, err;
};

CliRun RunPose(const std::string& args) {
  const std::string err_path = (std::filesystem::temp_directory_path() /
                                ("cvbar_pose_cli_test_" + std::to_string(::getpid())))
                                   .string();
  const std::string cmd = BinDir() + "/cvbar-pose " + args + " 2>" + err_path;
  CliRun r;
  FILE* p = ::popen(cmd.c_str(), "r");
  CVBAR_CHECK(p != nullptr);
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int status = ::pclose(p);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream e(err_path);
  r.err.assign(std::istreambuf_iterator<char>(e), {});
  std::filesystem::remove(err_path);
  return r;
}

class PoseCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(std::filesystem::exists(BinDir() + "/cvbar-pose")) << BinDir();
    server_ = std::make_unique<PoseServer>(&service_, PoseServer::Options{.port = 0});
    ASSERT_TRUE(server_->Start().ok());
  }
  std::string Connect() const {
    return "--connect 127.0.0.1:" + std::to_string(server_->port()) + " ";
  }

  FakePoseService service_;
  std::unique_ptr<PoseServer> server_;
};

TEST_F(PoseCliTest, GetJsonIsOneValidObjectWithThePose) {
  CliRun r = RunPose(Connect() + "get head --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<std::string> lines = Lines(r.out);
  ASSERT_EQ(lines.size(), 1u) << r.out;
  std::optional<Json> j = JsonParser(lines[0]).Parse();
  ASSERT_TRUE(j.has_value()) << lines[0];
  const ObjectPose want = service_.GetPose("head", std::nullopt).value();
  EXPECT_EQ((*j)["name"].str(), "head");
  EXPECT_TRUE((*j)["tracked"].boolean());
  EXPECT_EQ((*j)["stale_age_s"].num(), 0.0);
  EXPECT_EQ((*j)["dof"].num(), 6);
  ASSERT_EQ((*j)["position"].size(), 3u);
  ASSERT_EQ((*j)["orientation"].size(), 4u);
  ASSERT_EQ((*j)["velocity"].size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR((*j)["position"][i].num(), want.world_from_object.translation[i], 5e-7);
    EXPECT_NEAR((*j)["velocity"][i].num(), want.velocity_in_world[i], 5e-7);
  }
  const Eigen::Vector4d q(want.world_from_object.rotation.w(), want.world_from_object.rotation.x(),
                          want.world_from_object.rotation.y(), want.world_from_object.rotation.z());
  for (int i = 0; i < 4; ++i) EXPECT_NEAR((*j)["orientation"][i].num(), q[i], 5e-7);
}

TEST_F(PoseCliTest, GetAtPassesTheTime) {
  CliRun r = RunPose(Connect() + "get head --json --at " +
                     std::to_string(nettest::kRefNs + 1'000'000'000));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::optional<Json> j = JsonParser(r.out).Parse();
  ASSERT_TRUE(j.has_value()) << r.out;
  const ObjectPose want = service_.GetPose("head", std::nullopt).value();
  EXPECT_NEAR((*j)["position"][2].num(),
              want.world_from_object.translation.z() + want.velocity_in_world.z(), 5e-7);
}

TEST_F(PoseCliTest, UnknownObjectExitsNonZeroWithTheServerMessage) {
  CliRun r = RunPose(Connect() + "get foo");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(r.err, "cvbar-pose: get: no object named 'foo'\n");
}

TEST_F(PoseCliTest, ConnectionRefused) {
  const int port = server_->port();
  server_->Stop();
  CliRun r = RunPose("--connect 127.0.0.1:" + std::to_string(port) + " list");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err, "cvbar-pose: cannot connect to 127.0.0.1:" + std::to_string(port) +
                       ": connection refused\n");
}

TEST_F(PoseCliTest, ListStatsWorldTeachAsJson) {
  CliRun list = RunPose(Connect() + "list --json");
  ASSERT_EQ(list.exit_code, 0) << list.err;
  std::vector<std::string> lines = Lines(list.out);
  ASSERT_EQ(lines.size(), 2u);
  std::optional<Json> o = JsonParser(lines[1]).Parse();
  ASSERT_TRUE(o.has_value()) << lines[1];
  EXPECT_EQ((*o)["name"].str(), "wand");
  EXPECT_EQ((*o)["kind"].str(), "point");
  EXPECT_EQ((*o)["dof"].num(), 3);

  CliRun stats = RunPose(Connect() + "stats --json");
  ASSERT_EQ(stats.exit_code, 0) << stats.err;
  std::optional<Json> s = JsonParser(stats.out).Parse();
  ASSERT_TRUE(s.has_value()) << stats.out;
  EXPECT_NEAR((*s)["values"]["tracker.rate_hz"].num(), 59.94, 1e-9);
  EXPECT_EQ((*s)["values"]["server.clients"].num(), 1);  // filled in by the server

  CliRun world = RunPose(Connect() + "world --json");
  ASSERT_EQ(world.exit_code, 0) << world.err;
  std::optional<Json> w = JsonParser(world.out).Parse();
  ASSERT_TRUE(w.has_value()) << world.out;
  EXPECT_EQ((*w)["version"].num(), 3);
  ASSERT_EQ((*w)["nodes"].size(), 2u);
  EXPECT_EQ((*w)["nodes"][1]["mesh"].str(), "ch2.nii.gz");
  EXPECT_NEAR((*w)["nodes"][1]["position_in_parent"][1].num(), -0.1, 1e-9);

  CliRun teach = RunPose(Connect() + "teach --camera 1 --rect 10,20,30,40 --marker red --json");
  ASSERT_EQ(teach.exit_code, 0) << teach.err;
  std::optional<Json> t = JsonParser(teach.out).Parse();
  ASSERT_TRUE(t.has_value()) << teach.out;
  EXPECT_EQ((*t)["marker"].str(), "red");
  EXPECT_EQ((*t)["hue_max"].num(), 40);
  CliRun bad = RunPose(Connect() + "teach --camera 7 --rect 1,2,3,4 --marker red");
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_EQ(bad.err, "cvbar-pose: teach: camera 7: the rig has 2 cameras\n");
}

TEST_F(PoseCliTest, HumanStatsAreNameValueLines) {
  CliRun r = RunPose(Connect() + "stats");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("tracker.rate_hz 59.94\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("server.clients 1\n"), std::string::npos) << r.out;
}

TEST_F(PoseCliTest, WatchJsonPrintsOneFramePerLine) {
  std::atomic<bool> stop{false};
  std::thread publisher([&] {
    for (uint64_t seq = 1; !stop; ++seq) {
      server_->Publish(MakeFrame(seq));
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  });
  CliRun r = RunPose(Connect() + "watch --count 3 --json");
  stop = true;
  publisher.join();
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<std::string> lines = Lines(r.out);
  ASSERT_EQ(lines.size(), 3u) << r.out;
  double prev = 0;
  for (const std::string& line : lines) {
    std::optional<Json> j = JsonParser(line).Parse();
    ASSERT_TRUE(j.has_value()) << line;
    const double seq = (*j)["seq"].num();
    EXPECT_GT(seq, prev);
    prev = seq;
    const PoseFrame want = MakeFrame(static_cast<uint64_t>(seq));
    EXPECT_EQ((*j)["t_capture_ns"].num(), static_cast<double>(want.t_capture_ns));
    EXPECT_EQ((*j)["t_receive_ns"].num(), static_cast<double>(want.t_receive_ns));
    EXPECT_EQ((*j)["t_publish_ns"].num(), static_cast<double>(want.t_publish_ns));
    ASSERT_EQ((*j)["objects"].size(), want.objects.size());
    EXPECT_EQ((*j)["objects"][2]["name"].str(), "obj2");
    EXPECT_FALSE((*j)["objects"][2]["tracked"].boolean());
    EXPECT_NEAR((*j)["objects"][1]["position"][0].num(),
                want.objects[1].world_from_object.translation.x(), 5e-7);
  }
}

TEST_F(PoseCliTest, UsageErrorsExitTwoWithoutConnecting) {
  server_->Stop();  // nothing listens: usage errors must come first
  EXPECT_EQ(RunPose("").exit_code, 2);
  EXPECT_EQ(RunPose("frobnicate").exit_code, 2);
  EXPECT_EQ(RunPose("get").exit_code, 2);
  EXPECT_EQ(RunPose("get head --count 3").exit_code, 2);
  EXPECT_EQ(RunPose("--connect nohostport list").exit_code, 2);
  EXPECT_EQ(RunPose("teach --camera 0 --rect 1,2,3 --marker r").exit_code, 2);
  CliRun help = RunPose("--help");
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.out.find("usage: cvbar-pose"), std::string::npos);
  for (const char* text : {"list", "get NAME", "--at NS", "watch", "--count N", "stats", "world",
                           "teach", "--camera I", "--rect X,Y,W,H", "--marker NAME",
                           "--connect HOST:PORT", "--timeout MS", "--json", "--log-level SPEC"})
    EXPECT_NE(help.out.find(text), std::string::npos) << text;
}

TEST_F(PoseCliTest, UsageErrorsAreOneLineNamingTheOption) {
  server_->Stop();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"list --frobnicate", "--frobnicate: unknown option"},
      {"", "missing command"},
      {"frobnicate", "'frobnicate': unknown command"},
      {"get", "get: missing NAME"},
      {"get head --count 3", "--count: not an option of 'get'"},
      {"get head --at soon", "--at: 'soon' is not an integer"},
      {"watch --count", "--count: needs a value"},
      {"watch --count -1", "--count: must be >= 0"},
      {"--connect nohostport list", "--connect: 'nohostport' is not HOST:PORT"},
      {"--timeout 0 list", "--timeout: must be in [1, 3600000] ms"},
      {"teach --camera 0 --rect 1,2,3 --marker r",
       "--rect: '1,2,3' is not X,Y,W,H (pixels, W and H >= 1)"},
      {"teach --camera 0 --rect 1,2,3,4", "--marker: required by 'teach'"},
  };
  for (const auto& [args, want] : cases) {
    CliRun r = RunPose(args);
    EXPECT_EQ(r.exit_code, 2) << args;
    EXPECT_EQ(r.err, "cvbar-pose: " + want + " (see --help)\n") << args;
    EXPECT_EQ(r.out, "") << args;
  }
}

TEST_F(PoseCliTest, ClockPrintsOffsetUncertaintyRttAndSamples) {
  CliRun r = RunPose(Connect() + "clock --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::optional<Json> j = JsonParser(Lines(r.out).at(0)).Parse();
  ASSERT_TRUE(j.has_value()) << r.out;
  // Same host, same clock: the offset is within its own uncertainty of zero.
  EXPECT_LE(std::fabs((*j)["offset_ns"].num()), (*j)["uncertainty_ns"].num() + 1) << r.out;
  EXPECT_GE((*j)["rtt_ns"].num(), 0);
  EXPECT_EQ((*j)["samples"].num(), 9);  // the Hello and the burst of 8
  CliRun human = RunPose(Connect() + "clock");
  ASSERT_EQ(human.exit_code, 0) << human.err;
  for (const char* key : {"offset ", "uncertainty ", "rtt ", "samples "})
    EXPECT_NE(human.out.find(key), std::string::npos) << human.out;
}

TEST_F(PoseCliTest, WatchWithRateObjectsUdpAndById) {
  std::atomic<bool> stop{false};
  std::thread publisher([&] {
    for (uint64_t seq = 1; !stop; ++seq) {
      server_->Publish(MakeFrame(seq));
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  });
  CliRun r =
      RunPose(Connect() + "watch --count 8 --json --rate 50 --objects obj2,obj0 --udp --by-id");
  stop = true;
  publisher.join();
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<std::string> lines = Lines(r.out);
  ASSERT_EQ(lines.size(), 8u) << r.out;
  for (const std::string& line : lines) {
    std::optional<Json> j = JsonParser(line).Parse();
    ASSERT_TRUE(j.has_value()) << line;
    ASSERT_EQ((*j)["objects"].size(), 2u) << line;
    EXPECT_EQ((*j)["objects"][0]["name"].str(), "obj0");  // ids resolved to names
    EXPECT_EQ((*j)["objects"][1]["name"].str(), "obj2");
  }
  // Frames go over TCP until the daemon has the UDP handshake (a frame or two
  // on a loaded machine), then as datagrams.
  unsigned frames = 0, by_udp = 0;
  const size_t at = r.err.find("watch: ");
  ASSERT_NE(at, std::string::npos) << r.err;
  ASSERT_EQ(std::sscanf(r.err.c_str() + at, "watch: %u frames (%u by UDP)", &frames, &by_udp), 2)
      << r.err;
  EXPECT_EQ(frames, 8u) << r.err;
  EXPECT_GE(by_udp, 4u) << r.err;
  // Every StreamStats figure server/net/README.md names, the resyncs and the
  // datagrams dropped unread included (none here: only the daemon sends).
  unsigned lost = 0, late = 0, resynced = 99, rejected = 99;
  ASSERT_EQ(
      std::sscanf(r.err.c_str() + at,
                  "watch: %*u frames (%*u by UDP), %u lost, %u late, %u resynced, %u rejected",
                  &lost, &late, &resynced, &rejected),
      4)
      << r.err;
  EXPECT_EQ(resynced, 0u) << r.err;
  EXPECT_EQ(rejected, 0u) << r.err;
  // The daemon's side, through the Stats reply: the handshake it took.
  CliRun stats = RunPose(Connect() + "stats");
  ASSERT_EQ(stats.exit_code, 0) << stats.err;
  const size_t hs = stats.out.find("server.udp_handshakes ");
  ASSERT_NE(hs, std::string::npos) << stats.out;
  unsigned handshakes = 0;
  ASSERT_EQ(std::sscanf(stats.out.c_str() + hs, "server.udp_handshakes %u", &handshakes), 1);
  EXPECT_GE(handshakes, 1u) << stats.out;
  // (Not udp_stopped_unreachable: a datagram may reach the closed port
  // before the daemon reads the TCP end of stream.)
  for (const char* line : {"server.udp_handshakes_refused 0\n", "server.udp_stopped_lease 0\n"})
    EXPECT_NE(stats.out.find(line), std::string::npos) << stats.out;
  EXPECT_EQ(RunPose(Connect() + "watch --objects a,,b").exit_code, 2);
  EXPECT_NE(RunPose(Connect() + "watch --rate -1").err.find("--rate: must be >= 0"),
            std::string::npos);
}

TEST_F(PoseCliTest, SetAndParams) {
  CliRun set = RunPose(Connect() + "set filter.beta 7.5");
  EXPECT_EQ(set.exit_code, 0) << set.err;
  EXPECT_EQ(set.out, "filter.beta = 7.5\n");
  CliRun params = RunPose(Connect() + "params --json");
  EXPECT_EQ(params.exit_code, 0) << params.err;
  EXPECT_EQ(params.out,
            "{\"key\":\"filter.beta\",\"value\":\"7.5\",\"help\":\"filter gain (>= 0)\"}\n");
  CliRun bad = RunPose(Connect() + "set filter.beta x");
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_EQ(bad.err, "cvbar-pose: set: filter.beta = 'x': must be a number >= 0\n");
  CliRun unknown = RunPose(Connect() + "set nope 1");
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_EQ(unknown.err, "cvbar-pose: set: no parameter 'nope'\n");
}

TEST(PoseCliTokens, TokenFileAuthenticatesAndReadRoleIsRefused) {
  ::unsetenv("CVBAR_TOKEN");  // the child inherits the environment
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("cvbar_pose_cli_tokens_" + std::to_string(::getpid())))
                              .string();
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/tokens")
      << "read read-token-0123456789\ncontrol control-token-0123456789\n";
  std::filesystem::permissions(
      dir + "/tokens", std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  std::ofstream(dir + "/read") << "read-token-0123456789\n";
  std::ofstream(dir + "/control") << "control control-token-0123456789 operator\n";
  FakePoseService service;
  PoseServer::Options o{.bind_address = "0.0.0.0", .port = 0};
  o.token_file = dir + "/tokens";
  PoseServer server(&service, o);
  ASSERT_TRUE(server.Start().ok());
  const std::string c = "--connect 127.0.0.1:" + std::to_string(server.port()) + " ";
  CliRun no_token = RunPose(c + "list");
  EXPECT_EQ(no_token.exit_code, 1);
  EXPECT_NE(no_token.err.find("the server requires a token"), std::string::npos) << no_token.err;
  CliRun read_set = RunPose(c + "--token-file " + dir + "/read set filter.beta 1");
  EXPECT_EQ(read_set.exit_code, 1);
  EXPECT_EQ(read_set.err,
            "cvbar-pose: set: set parameter: needs a control token, this session has role read\n");
  CliRun read_list = RunPose(c + "--token-file " + dir + "/read list");
  EXPECT_EQ(read_list.exit_code, 0) << read_list.err;
  CliRun control_set = RunPose(c + "--token-file " + dir + "/control set filter.beta 1");
  EXPECT_EQ(control_set.exit_code, 0) << control_set.err;
  EXPECT_EQ(server.stats().permission_denied, 1u);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace cvbar
