// ConsoleServer (http_server.h): its options' check, Start/Stop, the io
// thread and the acceptor (with the refusal of connections over the bound),
// Send/Close/stats, and JsonError. Connections are http_session.cc and
// ws_session.cc (the pieces: http_internal.h).
#include "server/console/http_server.h"

#include <cctype>
#include <cmath>
#include <exception>
#include <memory>
#include <string>
#include <thread>
#include <utility>

#include "server/base/clock.h"
#include "server/base/json.h"
#include "server/base/log.h"
#include "server/console/http_internal.h"

namespace cvbar {
namespace console_internal {

std::string ErrorText(const beast::error_code& ec) {
  std::string s = ec.message();
  if (!s.empty()) s[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(s[0])));
  return s;
}

std::string EndpointText(const tcp::endpoint& ep) {
  const std::string addr = ep.address().to_string();
  return (ep.address().is_v6() ? "[" + addr + "]" : addr) + ":" + std::to_string(ep.port());
}

std::chrono::steady_clock::duration Seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(s));
}

bool ConsoleCore::MayLog(LogRateLimiter* limiter, const std::string& address) {
  return limiter->Allow(address, MonotonicNowNs());
}

void ConsoleCore::Run() {
  for (;;) {
    try {
      io.run();
      return;
    } catch (const std::exception& e) {  // handlers do not throw; belt and braces
      CVBAR_LOG(kError, "console", "io handler threw: %s", e.what());
    } catch (...) {
      CVBAR_LOG(kError, "console", "io handler threw an unknown exception");
    }
  }
}

void ConsoleCore::DoAccept() {
  acceptor.async_accept([this](const beast::error_code& ec, tcp::socket socket) {
    if (!acceptor.is_open()) return;
    if (ec) {
      if (ec == asio::error::operation_aborted) return;
      // E.g. out of file descriptors: back off instead of spinning.
      CVBAR_LOG(kWarn, "console", "accept failed: %s", ErrorText(ec).c_str());
      accept_retry.expires_after(std::chrono::milliseconds(100));
      accept_retry.async_wait([this](const beast::error_code& e) {
        if (!e && acceptor.is_open()) DoAccept();
      });
      return;
    }
    // Small answers and state messages go out at once, not after the peer's
    // delayed ACK (Nagle).
    beast::error_code ignored;
    socket.set_option(tcp::no_delay(true), ignored);
    if (connections.load() >= static_cast<uint64_t>(options.max_connections)) {
      ++refused;
      // Answered 503 while few are being refused; beyond that closed at once,
      // so that a flood costs no more than max_connections refusals.
      if (refusing < static_cast<size_t>(options.max_connections))
        std::make_shared<HttpSession>(this, std::move(socket))->Refuse();
    } else {
      std::make_shared<HttpSession>(this, std::move(socket))->Start();
    }
    DoAccept();
  });
}

void ConsoleCore::DoStop() {
  beast::error_code ec;
  acceptor.close(ec);
  accept_retry.cancel();
  std::vector<std::shared_ptr<HttpSession>> http;
  for (auto& [raw, weak] : http_sessions)
    if (auto s = weak.lock()) http.push_back(std::move(s));
  for (const auto& s : http) s->Shutdown();
  std::unordered_map<uint64_t, std::shared_ptr<WsSession>> ws;
  {
    std::lock_guard<std::mutex> lock(ws_mu);
    ws = ws_sessions;
  }
  for (auto& [id, s] : ws) s->Teardown();  // OnClose now, before Stop() returns
  work.reset();
}

}  // namespace console_internal

using console_internal::ConsoleCore;
using console_internal::EndpointText;
using console_internal::ErrorText;
using console_internal::tcp;
namespace asio = boost::asio;

HttpResponse JsonError(int status, const std::string& message) {
  return HttpResponse{status, "application/json", "{\"error\":" + JsonQuote(message) + "}", {}};
}

namespace {

Status CheckOptions(const ConsoleServerOptions& o) {
  if (o.bind.empty()) return InvalidArgument("console.bind: must not be empty");
  if (o.port < 0 || o.port > 65535)
    return InvalidArgument("console.port: must be in [0, 65535], got " + std::to_string(o.port));
  if (o.max_connections < 1 || o.max_connections > 65536)
    return InvalidArgument("console.max_connections: must be in [1, 65536], got " +
                           std::to_string(o.max_connections));
  auto bytes = [](const char* name, size_t v, size_t lo, size_t hi) {
    if (v >= lo && v <= hi) return OkStatus();
    return InvalidArgument(std::string("console.") + name + ": must be in [" + std::to_string(lo) +
                           ", " + std::to_string(hi) + "], got " + std::to_string(v));
  };
  CVBAR_RETURN_IF_ERROR(bytes("max_header_bytes", o.max_header_bytes, 256, size_t{1} << 20));
  CVBAR_RETURN_IF_ERROR(bytes("max_body_bytes", o.max_body_bytes, 0, size_t{1} << 30));
  CVBAR_RETURN_IF_ERROR(bytes("ws_queue_bytes", o.ws_queue_bytes, 1024, size_t{1} << 32));
  CVBAR_RETURN_IF_ERROR(bytes("ws_max_message_bytes", o.ws_max_message_bytes, 16, size_t{1} << 30));
  auto seconds = [](const char* name, double v) {
    if (std::isfinite(v) && v > 0 && v <= 86400) return OkStatus();
    return InvalidArgument(std::string("console.") + name + ": must be in (0, 86400] s, got " +
                           std::to_string(v));
  };
  CVBAR_RETURN_IF_ERROR(seconds("request_timeout_s", o.request_timeout_s));
  CVBAR_RETURN_IF_ERROR(seconds("idle_timeout_s", o.idle_timeout_s));
  CVBAR_RETURN_IF_ERROR(seconds("ws_stall_timeout_s", o.ws_stall_timeout_s));
  return OkStatus();
}

}  // namespace

struct ConsoleServer::Impl : ConsoleCore {
  using ConsoleCore::ConsoleCore;
};

ConsoleServer::ConsoleServer(ConsoleServerOptions options)
    : impl_(std::make_unique<Impl>(std::move(options))) {}

ConsoleServer::~ConsoleServer() {
  Stop();
  // Phase 2: the io thread is joined; sessions, acceptor and io_context go
  // with impl_.
}

void ConsoleServer::Route(const std::string& method, const std::string& path, Role min_role,
                          HttpHandler handler) {
  CVBAR_CHECK(!impl_->started);  // routes are fixed once the io thread runs
  console_internal::RouteEntry r;
  r.method = method;
  r.prefix = !path.empty() && path.back() == '*';
  r.path = r.prefix ? path.substr(0, path.size() - 1) : path;
  r.min_role = min_role;
  r.handler = std::move(handler);
  impl_->routes.push_back(std::move(r));
}

void ConsoleServer::SetWsHandler(WsHandler* handler) {
  CVBAR_CHECK(!impl_->started);
  impl_->ws_handler = handler;
}

Status ConsoleServer::Start() {
  Impl& d = *impl_;
  if (d.started) return FailedPrecondition("console server: started once already");
  CVBAR_RETURN_IF_ERROR(CheckOptions(d.options));
  boost::system::error_code ec;
  const asio::ip::address address = asio::ip::make_address(d.options.bind, ec);
  if (ec) return InvalidArgument("console.bind: '" + d.options.bind + "' is not an IP address");
  if (!d.options.tokens && !address.is_loopback())
    return InvalidArgument("console.bind '" + d.options.bind +
                           "' needs network.token_file (without tokens every client could "
                           "control the tracker; only loopback binds are allowed)");
  const tcp::endpoint endpoint(address, static_cast<uint16_t>(d.options.port));
  auto fail = [&](const std::string& what) {
    boost::system::error_code ignored;
    d.acceptor.close(ignored);
    return Unavailable("console " + EndpointText(endpoint) + ": " + what);
  };
  d.acceptor.open(endpoint.protocol(), ec);
  if (ec) return fail(ErrorText(ec));
  d.acceptor.set_option(tcp::acceptor::reuse_address(true), ec);
  d.acceptor.bind(endpoint, ec);
  if (ec) return fail(ErrorText(ec));
  d.acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) return fail(ErrorText(ec));
  port_ = d.acceptor.local_endpoint(ec).port();
  {
    std::lock_guard<std::mutex> lock(d.replies->mu);
    d.replies->io = &d.io;
  }
  d.started = true;
  d.work.emplace(d.io.get_executor());
  d.DoAccept();
  d.thread = std::thread([&d] { d.Run(); });
  CVBAR_LOG(kInfo, "console", "console server on %s%s",
            EndpointText(tcp::endpoint(address, static_cast<uint16_t>(port_.load()))).c_str(),
            d.options.tokens ? " (tokens required)" : "");
  return OkStatus();
}

void ConsoleServer::Stop() {
  Impl& d = *impl_;
  if (!d.thread.joinable()) return;
  CVBAR_CHECK(std::this_thread::get_id() != d.thread.get_id());  // not from a handler
  {
    std::lock_guard<std::mutex> lock(d.replies->mu);
    d.replies->io = nullptr;  // later Replies are dropped
  }
  // Phase 1: close everything on the io thread; run() returns once the
  // aborted handlers have run and released their sessions.
  asio::post(d.io, [&d] { d.DoStop(); });
  d.thread.join();
  port_ = 0;
}

void ConsoleServer::Send(uint64_t client, WsMessage message) {
  std::shared_ptr<console_internal::WsSession> session;
  {
    std::lock_guard<std::mutex> lock(impl_->ws_mu);
    auto it = impl_->ws_sessions.find(client);
    if (it == impl_->ws_sessions.end()) return;
    session = it->second;
  }
  session->Enqueue(std::move(message));
}

void ConsoleServer::Close(uint64_t client) {
  Impl* d = impl_.get();
  std::lock_guard<std::mutex> lock(d->replies->mu);  // the io context runs
  if (!d->replies->io) return;
  asio::post(d->io, [d, client] {
    std::shared_ptr<console_internal::WsSession> session;
    {
      std::lock_guard<std::mutex> l(d->ws_mu);
      auto it = d->ws_sessions.find(client);
      if (it == d->ws_sessions.end()) return;
      session = it->second;
    }
    session->Close();
  });
}

ConsoleServerStats ConsoleServer::stats() const {
  const Impl& d = *impl_;
  ConsoleServerStats s;
  s.connections = d.connections.load();
  s.ws_clients = d.ws_clients.load();
  s.requests = d.requests.load();
  s.refused = d.refused.load();
  s.bad_requests = d.bad_requests.load();
  s.timed_out = d.timed_out.load();
  s.auth_failures = d.auth_failures.load();
  s.forbidden = d.forbidden.load();
  s.ws_dropped = d.ws_dropped.load();
  s.ws_replaced = d.ws_replaced.load();
  s.bytes_sent = d.bytes_sent.load();
  return s;
}

}  // namespace cvbar
