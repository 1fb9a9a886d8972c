// The option tables of the daemon config's own sections (network, canvas and
// the top-level keys; server/base/option_table.h), the checks of those
// sections and of the tracking options, and the README's config table made
// from every table (ConfigTableMarkdown).
#include <arpa/inet.h>
#include <netinet/in.h>

#include <cmath>

#include "server/trackd/config.h"
#include "server/trackd/parameters.h"

namespace cvbar {

namespace {

// 127.0.0.0/8 or ::1 (also v4-mapped); anything else, names included, is not.
bool IsLoopbackAddress(const std::string& address) {
  in_addr v4{};
  if (::inet_pton(AF_INET, address.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (::inet_pton(AF_INET6, address.c_str(), &v6) != 1) return false;
  if (IN6_IS_ADDR_LOOPBACK(&v6)) return true;
  return IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127;
}

// A stage's Check() names its own fields ("motion.still_y"); in the file
// they live below "pipeline.".
Status PipelineError(const Status& s) {
  return s.ok() ? s : InvalidArgument("pipeline." + s.message());
}

}  // namespace

Status CheckTrackerOptions(const TrackerOptions& t) {
  CVBAR_RETURN_IF_ERROR(CheckTrackerRanges(t));
  CVBAR_RETURN_IF_ERROR(PipelineError(t.front_end.Check()));
  CVBAR_RETURN_IF_ERROR(PipelineError(t.correspondence.Check()));
  CVBAR_RETURN_IF_ERROR(PipelineError(t.triangulation.Check()));
  CVBAR_RETURN_IF_ERROR(PipelineError(t.rigid_body.Check()));
  return t.Check();
}

// One row per option, laid out as in server/trackd/parameters.cc.
// clang-format off
template <>
const std::vector<OptionField<NetworkOptions>>& OptionFieldsOf() {
  using O = NetworkOptions;
  static const std::vector<OptionField<O>> f = {
      {"bind", &O::bind_address, kText, kFileOnly,
       "listening address, TCP and UDP (not empty; --bind)"},
      {"port", &O::port, {0, 65535, ""}, kFileOnly, "TCP port (0: any free port; --port)"},
      // Each client is a socket, a send queue and a slot in every fan-out.
      {"max_clients", &O::max_clients, {1, 4096, "clients"}, kFileOnly, "client limit"},
      // The server counts milliseconds; an hour is no longer a handshake or
      // a stall.
      {"hello_timeout_s", &O::hello_timeout_s, {1e-3, 3600, "s"}, kFileOnly,
       "a client's first message (Subscribe or a query) must come within this"},
      {"write_timeout_s", &O::write_timeout_s, {1e-3, 3600, "s"}, kFileOnly,
       "a client whose writes stall this long is dropped"},
      {"udp_port", &O::udp_port, {-1, 65535, ""}, kFileOnly,
       "UDP stream port, on network.bind (-1: the TCP port's number, or any free port when that "
       "is taken; 0: any free port; > 0: exactly this one, or the daemon does not start)"},
      // Clients renew every lease / 5: under 0.1 s that is a renewal every
      // couple of frames; a lease of 10 minutes streams to a vanished client
      // for that long.
      {"udp_lease_s", &O::udp_lease_s, {0.1, 600, "s"}, kFileOnly,
       "a client's UDP handshake holds its endpoint this long (clients renew every lease / 5)"},
      // One datagram per PoseFrame, and no source is faster than 10 kHz
      // (source.fps).
      {"udp_max_rate_hz", &O::udp_max_rate_hz, {1, 10000, "Hz"}, kFileOnly,
       "datagrams per second per session, at most"},
      // Relative to the config file; mode 0600 (server/net/access.h).
      {"token_file", &O::token_file, kText, kFileOnly,
       "access tokens of the pose service (`ROLE TOKEN [NAME]` lines, mode 0600); required when "
       "bind is not a loopback address, and when given every client must authenticate "
       "(--token-file); empty: none"},
  };
  return f;
}

template <>
const std::vector<OptionField<CanvasSize>>& OptionFieldsOf() {
  using O = CanvasSize;
  // A projection canvas is a screen or a wall: under 100 m.
  static const std::vector<OptionField<O>> f = {
      {"width_m", &O::width_m, {0, 100, "m", true, true}, kFileOnly,
       "projection canvas width, centred on the world origin in the z = 0 plane; sent to "
       "renderers"},
      {"height_m", &O::height_m, {0, 100, "m", true, true}, kFileOnly, "canvas height"},
  };
  return f;
}

template <>
const std::vector<OptionField<ConsoleConfig>>& OptionFieldsOf() {
  using O = ConsoleConfig;
  static const std::vector<OptionField<O>> f = {
      {"enabled", &O::enabled, kBool, kFileOnly,
       "serve the operator console in the browser (--console)"},
      {"bind", &O::bind_address, kText, kFileOnly,
       "the console's listening address (not empty; other than loopback only with "
       "network.token_file)"},
      {"port", &O::port, {0, 65535, ""}, kFileOnly, "the console's HTTP port (0: any free port)"},
      {"root", &O::root, kText, kFileOnly,
       "folder of the console's pages (empty: build/console beside the binary, or "
       "PREFIX/share/cvbar/console)"},
      // opentrack caps its preview at 15/s to save CPU; a camera runs at 60.
      {"image_rate_hz", &O::image_rate_hz, {0.5, 60, "Hz"}, kFileOnly,
       "JPEG images a second per camera view, at most, and only while a browser watches"},
      // Plots and the 3D view; faster than a screen refreshes buys nothing.
      {"state_rate_hz", &O::state_rate_hz, {1, 60, "Hz"}, kFileOnly,
       "state messages (poses, markers, figures) a second per browser, at most"},
      {"jpeg_quality", &O::jpeg_quality, {10, 100, ""}, kFileOnly, "JPEG quality of camera views"},
      // Each connection may hold a request and a WebSocket queue
      // (server/console/http_server.h states the bound).
      {"max_connections", &O::max_connections, {1, 256, "connections"}, kFileOnly,
       "HTTP and WebSocket connections at once"},
  };
  return f;
}

template <>
const std::vector<OptionField<DaemonConfig>>& OptionFieldsOf() {
  using O = DaemonConfig;
  static const std::vector<OptionField<O>> f = {
      {"name", &O::name, kText, kFileOnly, "server name sent to clients"},
      // Relative to the config file (LoadCalibrationRig reads it).
      {"calibration", &O::calibration, kText, kFileOnly,
       "camera rig file, or an OpenCV stereo file (`cvbar-calib stereo`'s `stereo.yml`, told "
       "apart by its `%YAML:1.0` header; 5-coefficient model only) read as a two-camera rig "
       "named after source.cameras (else left, right); empty: the source's own rig (only the "
       "synthetic rig has one)"},
      // Ten minutes of history at 1 kHz is 600k poses per object.
      {"history_s", &O::history_s, {0, 600, "s", true}, kFileOnly,
       "pose history kept for time queries"},
      // A second past the newest measurement a prediction is a guess.
      {"max_extrapolation_s", &O::max_extrapolation_s, {0, 1, "s"}, kFileOnly,
       "how far past the newest measurement a pose may be predicted"},
      // A health line at least once a day; 0: never.
      {"stats_interval_s", &O::stats_interval_s, {0, 86400, "s"}, kFileOnly,
       "seconds between health lines (0: none); --stats-interval overrides it"},
  };
  return f;
}

// clang-format on

Status NetworkOptions::Check() const {
  if (bind_address.empty()) return InvalidArgument("network.bind: must not be empty");
  CVBAR_RETURN_IF_ERROR(CheckOptionFields("network", *this));
  if (token_file.empty() && !IsLoopbackAddress(bind_address))
    return InvalidArgument("network.token_file: required when network.bind is " + bind_address +
                           " (not a loopback address); see README, Security model");
  return OkStatus();
}

PoseServer::Options NetworkOptions::ServerOptions() const {
  PoseServer::Options o;
  o.bind_address = bind_address;
  o.port = port;
  o.max_clients = max_clients;
  o.hello_timeout_ms = static_cast<int>(std::lround(hello_timeout_s * 1e3));
  o.write_timeout_ms = static_cast<int>(std::lround(write_timeout_s * 1e3));
  o.token_file = token_file;
  o.udp_port = udp_port;
  o.udp_lease_ms = static_cast<int>(std::lround(udp_lease_s * 1e3));
  o.udp_max_datagrams_per_s = udp_max_rate_hz;
  return o;
}

Status CanvasSize::Check() const { return CheckOptionFields("canvas", *this); }

Status ConsoleConfig::Check() const {
  if (bind_address.empty()) return InvalidArgument("console.bind: must not be empty");
  return CheckOptionFields("console", *this);
}

bool ConsoleBindNeedsTokens(const std::string& bind) { return !IsLoopbackAddress(bind); }

std::string ConfigTableMarkdown() {
  const DaemonConfig d = DefaultConfig();
  std::string t = kOptionTableMarkdownHeader;
  (void)ForEachConfigSection(d, [&t](const std::string& where, const auto& section) {
    // The objects' filters (one per object, so not a section) come before
    // the top-level keys, the last section.
    if (where.empty()) t += OptionFieldsMarkdown("objects[].filter.", FilterOptions{});
    t += OptionFieldsMarkdown(where.empty() ? where : where + ".", section);
    return OkStatus();
  });
  t += "\nDefaults are the embedded default's (`cvbar-trackd --print-config`); an object's "
       "`filter` fields default as above whatever its `kind`. `cvbar-pose set` names an object's "
       "filter fields `objects.NAME.filter.KEY` (`cvbar-pose params` lists them).\n";
  return t;
}

}  // namespace cvbar
