// PoseClient: its options, connecting (resolve, connect, the server's Hello,
// Authenticate, the clock sync burst), losing and restoring the connection,
// and ReadClientToken. The rest of the client is in the files that
// client/pose/pose_client_impl.h lists.
#include "client/pose/pose_client.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "client/pose/pose_client_impl.h"
#include "proto/convert.h"
#include "server/base/log.h"

namespace cvbar {
namespace {
namespace asio = boost::asio;
}  // namespace

Status PoseClient::Options::Check() const {
  if (host.empty()) return InvalidArgument("pose_client.host: must not be empty");
  if (port < 1 || port > 65535)
    return InvalidArgument("pose_client.port: must be in [1, 65535], got " + std::to_string(port));
  if (connect_timeout_ms < 1)
    return InvalidArgument("pose_client.connect_timeout_ms: must be >= 1, got " +
                           std::to_string(connect_timeout_ms));
  if (query_timeout_ms < 1)
    return InvalidArgument("pose_client.query_timeout_ms: must be >= 1, got " +
                           std::to_string(query_timeout_ms));
  if (max_frame_bytes < 1 || max_frame_bytes > (size_t{1} << 30))
    return InvalidArgument("pose_client.max_frame_bytes: must be in [1, 2^30], got " +
                           std::to_string(max_frame_bytes));
  if (!std::isfinite(max_rate_hz) || max_rate_hz < 0)
    return InvalidArgument(
        "pose_client.max_rate_hz: must be finite and >= 0 (0: every frame), got " +
        std::to_string(max_rate_hz));
  for (const std::string& o : objects)
    if (o.empty()) return InvalidArgument("pose_client.objects: empty object name");
  if (udp_port < 0 || udp_port > 65535)
    return InvalidArgument("pose_client.udp_port: must be in [0, 65535], got " +
                           std::to_string(udp_port));
  if (udp_fallback_ms < 1)
    return InvalidArgument("pose_client.udp_fallback_ms: must be >= 1, got " +
                           std::to_string(udp_fallback_ms));
  if (clock_sync_burst < 0 || clock_sync_burst > 64)
    return InvalidArgument("pose_client.clock_sync_burst: must be in [0, 64], got " +
                           std::to_string(clock_sync_burst));
  if (clock_sync_interval_ms < 0)
    return InvalidArgument("pose_client.clock_sync_interval_ms: must be >= 0 (0: never), got " +
                           std::to_string(clock_sync_interval_ms));
  return OkStatus();
}

PoseClient::PoseClient(Options options) : impl_(std::make_unique<Impl>(std::move(options))) {}

PoseClient::~PoseClient() { Close(); }

Status PoseClient::Connect() {
  impl_->want_subscription = false;
  impl_->lost_reason = OkStatus();
  return impl_->Dial();
}

Status PoseClient::Reconnect() { return impl_->Reconnect(); }

void PoseClient::Close() {
  impl_->CloseSocket();
  impl_->lost_reason = Unavailable("not connected to " + impl_->where + " (closed)");
}

bool PoseClient::connected() const { return impl_->connected; }

const ServerInfo& PoseClient::server_info() const { return impl_->info; }

const std::string& PoseClient::role() const { return impl_->role; }

void PoseClient::Impl::CloseSocket() {
  boost::system::error_code ec;
  if (socket.is_open()) {
    socket.shutdown(tcp::socket::shutdown_both, ec);
    socket.close(ec);
  }
  CloseUdp();
  stream.udp_active = false;
  connected = false;
  subscribed = false;
}

// Marks the connection dead; returns the UNAVAILABLE status to report.
Status PoseClient::Impl::Lost(const std::string& why) {
  std::string msg = "connection to " + where + " lost: " + why;
  if (!server_error.ok()) msg += " (server said " + server_error.ToString() + ")";
  CloseSocket();
  lost_reason = Unavailable(msg);
  CVBAR_LOG(kDebug, "net", "%s", msg.c_str());
  return lost_reason;
}

void PoseClient::Impl::ResetSessionState() {
  decoder.Reset();
  got_hello = false;
  info = ServerInfo{};
  role.clear();
  server_error = OkStatus();
  pending_id = 0;
  reply.reset();
  newest.Clear();
  frames_received = frames_returned = 0;
  world.reset();
  sync.Reset();
  clock_pending.clear();
  clock_unsupported = false;
  id_names.clear();
  descriptions_version = 0;
  stream_seq.Reset();
  stream = PoseClient::StreamStats{};
  udp_server_port = 0;
  udp_nonce.clear();
  udp_lease_ms = 0;
}

Status PoseClient::Impl::Dial() {
  CVBAR_RETURN_IF_ERROR(options.Check());
  CloseSocket();
  ResetSessionState();
  const Clock::time_point deadline = DeadlineAfter(options.connect_timeout_ms);
  const std::string prefix = "cannot connect to " + where + ": ";

  tcp::resolver resolver(io);
  bool resolved = false;
  boost::system::error_code ec;
  tcp::resolver::results_type endpoints;
  resolver.async_resolve(options.host, std::to_string(options.port),
                         [&](const boost::system::error_code& e, tcp::resolver::results_type r) {
                           ec = e;
                           endpoints = std::move(r);
                           resolved = true;
                         });
  if (!RunUntil(resolved, deadline, [&] { resolver.cancel(); }) ||
      ec == asio::error::operation_aborted)
    return Unavailable(prefix + "name lookup timed out");
  if (ec) return Unavailable(prefix + ErrorText(ec));

  // The Hello's t0: the server cannot send it before the connect began
  // (taken after, it could postdate the Hello and break the bound).
  connected_ns = Now();
  bool dialled = false;
  asio::async_connect(socket, endpoints,
                      [&](const boost::system::error_code& e, const tcp::endpoint&) {
                        ec = e;
                        dialled = true;
                      });
  if (!RunUntil(dialled, deadline,
                [&] {
                  boost::system::error_code ig;
                  socket.close(ig);
                }) ||
      ec == asio::error::operation_aborted) {
    CloseSocket();
    return Unavailable(prefix + "timed out after " + std::to_string(options.connect_timeout_ms) +
                       " ms");
  }
  if (ec) {
    CloseSocket();
    return Unavailable(prefix + ErrorText(ec));
  }
  socket.set_option(tcp::no_delay(true), ec);
  socket.non_blocking(true, ec);  // for Drain(); async operations are unaffected
  connected = true;
  next_clock_sync = DeadlineAfter(options.clock_sync_interval_ms);  // not before the burst

  Status s = WaitFor([&] { return got_hello || !server_error.ok(); }, deadline);
  if (!server_error.ok()) {  // e.g. RESOURCE_EXHAUSTED: server is full
    Status why(server_error.code(), prefix + server_error.message());
    CloseSocket();
    return why;
  }
  if (!s.ok()) {
    CloseSocket();
    if (s.code() == StatusCode::kDeadlineExceeded)
      return Status(StatusCode::kDeadlineExceeded, prefix + "no Hello within " +
                                                       std::to_string(options.connect_timeout_ms) +
                                                       " ms (not a cvbar pose server?)");
    return Unavailable(prefix + s.message());
  }
  CVBAR_LOG(kDebug, "net", "connected to %s ('%s', protocol %u)", where.c_str(),
            info.server_name.c_str(), info.protocol_version);
  // Authenticate before anything else: the server refuses other queries
  // (ClockSync included) and Subscribe from an unauthenticated session.
  if (!info.auth_required) {
    role = "control";
  } else if (Status a = Authenticate(deadline); !a.ok()) {
    CloseSocket();
    lost_reason = a;
    return a;
  }
  next_clock_sync = DeadlineAfter(options.clock_sync_interval_ms);  // not during the burst
  if (options.clock_sync_burst > 0) {
    if (Status cs = SyncClock(options.clock_sync_burst); !cs.ok())
      CVBAR_LOG(kDebug, "net", "%s: no clock sync: %s", where.c_str(), cs.ToString().c_str());
  }
  next_clock_sync = DeadlineAfter(options.clock_sync_interval_ms);
  return OkStatus();
}

// Sends Options::token and waits for the AuthResult (by hand, not through
// Call: that could dial again).
Status PoseClient::Impl::Authenticate(Clock::time_point deadline) {
  const std::string prefix = "cannot connect to " + where + ": ";
  if (options.token.empty())
    return Status(StatusCode::kUnauthenticated,
                  prefix + "the server requires a token (--token-file FILE or CVBAR_TOKEN)");
  v1::Message m;
  v1::Query* q = m.mutable_query();
  q->set_request_id(next_request_id++);
  q->mutable_authenticate()->set_token(options.token);
  pending_id = q->request_id();
  reply.reset();
  Status s = Send(m, deadline);
  if (s.ok()) s = WaitFor([&] { return reply.has_value() || !server_error.ok(); }, deadline);
  pending_id = 0;
  if (!s.ok() || !reply) {
    if (!server_error.ok()) return Status(server_error.code(), prefix + server_error.message());
    return Status(s.code(), prefix + "authenticating: " + s.message());
  }
  v1::Reply r = std::move(*reply);
  reply.reset();
  if (r.result_case() == v1::Reply::kError) {
    const Status e = FromProto(r.error());
    return Status(e.code(), prefix + e.message());
  }
  if (r.result_case() != v1::Reply::kAuth) return WrongKind("Authenticate", r);
  role = r.auth().role();
  CVBAR_LOG(kDebug, "net", "authenticated to %s: role %s", where.c_str(), role.c_str());
  return OkStatus();
}

Status PoseClient::Impl::Reconnect() {
  const bool resubscribe = want_subscription;
  CVBAR_RETURN_IF_ERROR(Dial());
  if (resubscribe) CVBAR_RETURN_IF_ERROR(SendSubscribe());
  return OkStatus();
}

// Makes sure a connection is up (dialling again with auto_reconnect) and
// notices a connection the server closed since the last call.
Status PoseClient::Impl::Ensure() {
  if (connected) {
    Status s = Drain();
    if (s.ok() || !options.auto_reconnect) return s;
  }
  if (!options.auto_reconnect)
    return lost_reason.ok() ? Unavailable("not connected to " + where + " (call Connect())")
                            : lost_reason;
  return Reconnect();
}

bool PoseClient::Impl::Retryable(const Status& s, int attempt) const {
  return attempt == 0 && options.auto_reconnect && s.code() == StatusCode::kUnavailable;
}

Result<std::string> ReadClientToken(const std::string& token_file) {
  if (token_file.empty()) {
    const char* env = std::getenv("CVBAR_TOKEN");
    return std::string(env ? env : "");
  }
  std::ifstream f(token_file);
  if (!f) return NotFound(token_file + ": cannot read the token file");
  std::string line;
  for (int n = 0; n < 10000 && std::getline(f, line); ++n) {
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    std::string first, second;
    if (!(words >> first)) continue;
    if ((first == "read" || first == "control") && words >> second) return second;
    return first;
  }
  return InvalidArgument(token_file + ": no token in it");
}

}  // namespace cvbar
