// PoseServer (server/net/pose_server.h): its options' check, Start/Stop, the
// io thread and acceptor, and Publish/PublishWorld. The sessions, the
// fan-out and the UDP stream are in the files server/net/server_core.h lists.
#include "server/net/pose_server.h"

#include <atomic>
#include <boost/asio.hpp>
#include <cctype>
#include <chrono>
#include <exception>
#include <memory>
#include <string>
#include <thread>
#include <utility>

#include "proto/convert.h"
#include "proto/framing.h"
#include "server/base/clock.h"
#include "server/base/log.h"
#include "server/net/access.h"
#include "server/net/server_core.h"
#include "server/net/session.h"
#include "server/net/subscription.h"

namespace cvbar {
namespace net_internal {

std::string ErrorText(const boost::system::error_code& ec) {
  std::string s = ec.message();
  if (!s.empty()) s[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(s[0])));
  return s;
}

std::string EndpointText(const tcp::endpoint& ep) {
  const std::string addr = ep.address().to_string();
  const std::string host = ep.address().is_v6() ? "[" + addr + "]" : addr;
  return host + ":" + std::to_string(ep.port());
}

Buffer ServerCore::Encode(const v1::Message& m) const {
  auto out = std::make_shared<std::string>();
  if (Status s = AppendFrame(m, out.get(), options.max_frame_bytes); !s.ok()) {
    CVBAR_LOG(kWarn, "net", "not sending a message: %s", s.ToString().c_str());
    return nullptr;
  }
  return out;
}

void ServerCore::Run() {
  for (;;) {
    try {
      io.run();
      return;
    } catch (const std::exception& e) {  // handlers do not throw; belt and braces
      CVBAR_LOG(kError, "net", "io handler threw: %s", e.what());
    } catch (...) {
      CVBAR_LOG(kError, "net", "io handler threw an unknown exception");
    }
  }
}

void ServerCore::DoAccept() {
  acceptor.async_accept([this](const boost::system::error_code& ec, tcp::socket socket) {
    if (!acceptor.is_open()) return;
    if (ec) {
      if (ec == asio::error::operation_aborted) return;
      // E.g. out of file descriptors: back off instead of spinning.
      CVBAR_LOG(kWarn, "net", "accept failed: %s", ErrorText(ec).c_str());
      accept_retry.expires_after(std::chrono::milliseconds(100));
      accept_retry.async_wait([this](const boost::system::error_code& e) {
        if (!e && acceptor.is_open()) DoAccept();
      });
      return;
    }
    auto session = std::make_shared<PoseSession>(this, std::move(socket));
    sessions.insert(session);
    if (clients.load() >= static_cast<size_t>(options.max_clients)) {
      session->Reject(ResourceExhausted("server is full (" + std::to_string(options.max_clients) +
                                        " clients)"));
    } else {
      session->Start();
    }
    DoAccept();
  });
}

void ServerCore::DoStop() {
  boost::system::error_code ec;
  acceptor.close(ec);
  accept_retry.cancel();
  auto copy = sessions;
  for (const auto& s : copy) s->Close("server stopping");
  sessions.clear();
  udp_sessions.clear();
  barriers.Clear();
  udp.Close();
  last_world.reset();
  work.reset();
}

}  // namespace net_internal

namespace {

namespace asio = boost::asio;
using net_internal::Buffer;
using net_internal::EndpointText;
using net_internal::ErrorText;
using net_internal::ServerCore;
using net_internal::tcp;
using net_internal::udp;

}  // namespace

struct PoseServer::Impl : ServerCore {
  using ServerCore::ServerCore;
};

Status PoseServer::Options::Check() const {
  if (bind_address.empty()) return InvalidArgument("pose_server.bind_address: must not be empty");
  if (port < 0 || port > 65535)
    return InvalidArgument("pose_server.port: must be in [0, 65535], got " + std::to_string(port));
  if (max_clients < 1)
    return InvalidArgument("pose_server.max_clients: must be >= 1, got " +
                           std::to_string(max_clients));
  if (max_queued_frames < 1) return InvalidArgument("pose_server.max_queued_frames: must be >= 1");
  if (max_frame_bytes < 1024 || max_frame_bytes > (size_t{1} << 30))
    return InvalidArgument("pose_server.max_frame_bytes: must be in [1024, 2^30], got " +
                           std::to_string(max_frame_bytes));
  if (send_buffer_bytes < 0)
    return InvalidArgument("pose_server.send_buffer_bytes: must be >= 0 (0: OS default), got " +
                           std::to_string(send_buffer_bytes));
  if (send_threads < 0 || send_threads > 16)
    return InvalidArgument("pose_server.send_threads: must be in [0, 16], got " +
                           std::to_string(send_threads));
  if (linger_ms < 0)
    return InvalidArgument("pose_server.linger_ms: must be >= 0, got " + std::to_string(linger_ms));
  if (hello_timeout_ms < 1)
    return InvalidArgument("pose_server.hello_timeout_ms: must be >= 1, got " +
                           std::to_string(hello_timeout_ms));
  if (write_timeout_ms < 1)
    return InvalidArgument("pose_server.write_timeout_ms: must be >= 1, got " +
                           std::to_string(write_timeout_ms));
  if (idle_timeout_ms < 0)
    return InvalidArgument("pose_server.idle_timeout_ms: must be >= 0 (0: none), got " +
                           std::to_string(idle_timeout_ms));
  if (udp_port < -1 || udp_port > 65535)
    return InvalidArgument(
        "pose_server.udp_port: must be in [-1, 65535] (-1: the TCP port's number, 0: any), got " +
        std::to_string(udp_port));
  if (udp_lease_ms < 100 || udp_lease_ms > 600'000)
    return InvalidArgument("pose_server.udp_lease_ms: must be in [100, 600000], got " +
                           std::to_string(udp_lease_ms));
  if (!(udp_max_datagrams_per_s >= 1 && udp_max_datagrams_per_s <= 1e6))
    return InvalidArgument("pose_server.udp_max_datagrams_per_s: must be in [1, 1e6], got " +
                           std::to_string(udp_max_datagrams_per_s));
  // Linux limits: TCP_KEEPIDLE and TCP_KEEPINTVL <= 32767 s, TCP_KEEPCNT <= 127.
  if (keepalive_idle_s < 0 || keepalive_idle_s > 32767)
    return InvalidArgument("pose_server.keepalive_idle_s: must be in [0, 32767] (0: off), got " +
                           std::to_string(keepalive_idle_s));
  if (keepalive_idle_s > 0 && (keepalive_interval_s < 1 || keepalive_interval_s > 32767))
    return InvalidArgument("pose_server.keepalive_interval_s: must be in [1, 32767], got " +
                           std::to_string(keepalive_interval_s));
  if (keepalive_idle_s > 0 && (keepalive_count < 1 || keepalive_count > 127))
    return InvalidArgument("pose_server.keepalive_count: must be in [1, 127], got " +
                           std::to_string(keepalive_count));
  return OkStatus();
}

PoseServer::PoseServer(PoseService* service, Options options)
    : impl_(std::make_unique<Impl>(service, std::move(options))) {
  CVBAR_CHECK(service != nullptr);
}

PoseServer::~PoseServer() {
  Stop();
  // Phase 2: the io thread is joined; sessions, acceptor and io_context are
  // freed with impl_.
}

Status PoseServer::Start() {
  Impl& d = *impl_;
  if (d.running.load()) return FailedPrecondition("pose server: already started");
  CVBAR_RETURN_IF_ERROR(d.options.Check());
  boost::system::error_code ec;
  const asio::ip::address address = asio::ip::make_address(d.options.bind_address, ec);
  if (ec)
    return InvalidArgument("pose_server.bind_address: '" + d.options.bind_address +
                           "' is not an IP address");
  const tcp::endpoint endpoint(address, static_cast<uint16_t>(d.options.port));
  const std::string where = EndpointText(endpoint);
  d.tokens.reset();
  if (!d.options.token_file.empty()) {
    Result<TokenTable> tokens = LoadTokenFile(d.options.token_file);
    if (!tokens.ok())
      return Status(tokens.status().code(), "pose_server.token_file: " + tokens.status().message());
    d.tokens = std::move(tokens).value();
  } else if (!address.is_loopback()) {
    return InvalidArgument("pose_server.token_file: required to bind " + d.options.bind_address +
                           " (not a loopback address): without tokens any host could teach or "
                           "retune the tracker");
  }
  auto fail = [&](const std::string& what) {
    boost::system::error_code ignored;
    d.acceptor.close(ignored);
    return Unavailable(where + ": " + what);
  };
  d.acceptor.open(endpoint.protocol(), ec);
  if (ec) return fail(ErrorText(ec));
  // SO_REUSEADDR lets a restarted daemon bind while old connections sit in
  // TIME_WAIT; it does not let two listeners share a port on Linux.
  d.acceptor.set_option(tcp::acceptor::reuse_address(true), ec);
  d.acceptor.bind(endpoint, ec);
  if (ec) return fail(ErrorText(ec));
  d.acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) return fail(ErrorText(ec));
  d.bound_port = d.acceptor.local_endpoint(ec).port();
  if (Status u = d.OpenUdp(address); !u.ok()) {
    boost::system::error_code ignored;
    d.acceptor.close(ignored);
    d.bound_port = 0;
    return u;
  }

  d.published.Clear();  // what a previous run left
  d.published_world.Clear();
  d.io.restart();
  d.work.emplace(d.io.get_executor());
  d.running = true;
  d.DoAccept();
  d.udp.StartReceiving(
      [&d](const std::string& nonce, const udp::endpoint& from) { d.OnUdpHandshake(nonce, from); },
      [&d](const udp::endpoint& to, int error) { d.OnUdpUnreachable(to, error); });
  d.thread = std::thread([&d] { d.Run(); });
  CVBAR_LOG(
      kInfo, "net", "pose server listening on %s",
      EndpointText(tcp::endpoint(address, static_cast<uint16_t>(d.bound_port.load()))).c_str());
  if (d.tokens)
    CVBAR_LOG(kInfo, "net", "clients must authenticate: %zu token%s from %s",
              d.tokens->tokens.size(), d.tokens->tokens.size() == 1 ? "" : "s",
              d.options.token_file.c_str());
  return OkStatus();
}

int PoseServer::port() const { return impl_->bound_port.load(); }
bool PoseServer::running() const { return impl_->running.load(); }
size_t PoseServer::client_count() const { return impl_->clients.load(); }
uint64_t PoseServer::frames_dropped() const { return impl_->dropped.load(); }
ServerStats PoseServer::stats() const { return impl_->CurrentStats(); }

void PoseServer::Publish(const PoseFrame& frame) {
  Impl* d = impl_.get();
  if (!d->running.load() || d->subscribers.load() == 0) return;
  v1::Message m;
  ToProto(frame, m.mutable_pose_frame());
  // Serialised once here, unframed: subscribers with options share the
  // io thread's encodings (FrameEncodings), and each adds its stream_seq.
  Status s;
  if (m.ByteSizeLong() > d->options.max_frame_bytes)
    s = ResourceExhausted("frame of " + std::to_string(m.ByteSizeLong()) +
                          " bytes exceeds the maximum frame size of " +
                          std::to_string(d->options.max_frame_bytes) + " bytes");
  if (!s.ok()) {
    const int64_t now = MonotonicNowNs();
    int64_t last = d->oversize_warned_ns.load();
    if (now - last > 1'000'000'000 && d->oversize_warned_ns.compare_exchange_strong(last, now))
      CVBAR_LOG(kWarn, "net", "PoseFrame %llu not published: %s",
                static_cast<unsigned long long>(frame.seq), s.ToString().c_str());
    return;
  }
  auto all = std::make_shared<const std::string>(m.SerializeAsString());
  auto encodings = std::make_shared<FrameEncodings>(std::move(*m.mutable_pose_frame()),
                                                    std::move(all), d->options.max_frame_bytes);
  if (d->published.Push(std::move(encodings))) asio::post(d->io, [d] { d->DrainPublished(); });
}

void PoseServer::PublishWorld(const WorldSnapshot& world) {
  Impl* d = impl_.get();
  if (!d->running.load()) return;
  v1::Message m;
  ToProto(world, m.mutable_world());
  Buffer buf = d->Encode(m);
  if (!buf) return;
  if (d->published_world.Push(std::move(buf))) asio::post(d->io, [d] { d->DrainPublishedWorld(); });
}

void PoseServer::Stop() {
  Impl& d = *impl_;
  if (!d.thread.joinable()) return;
  CVBAR_CHECK(std::this_thread::get_id() != d.thread.get_id());  // not from a handler
  d.running = false;
  // Phase 1: close everything on the io thread; run() returns once the
  // aborted handlers have run and released their sessions.
  asio::post(d.io, [&d] { d.DoStop(); });
  d.thread.join();
  d.bound_port = 0;
  d.subscribers = 0;
}

}  // namespace cvbar
