// Inside ConsoleServer (module server/console; not part of its surface,
// http_server.h): the state its connections share (ConsoleCore), one HTTP
// connection (HttpSession), one WebSocket client (WsSession), and the small
// request helpers they use.
//
// The pieces live in:
//   http_server.cc   the server: options check, Start/Stop, acceptor, the io
//                    thread, refusals (503), Send/Close/stats, JsonError
//   http_request.cc  request targets, percent-decoding, presented tokens,
//                    the Host/Origin checks
//   http_session.cc  one HTTP connection: deadlines, parsing with limits,
//                    access, routing, replies, static files, the upgrade
//   ws_session.cc    one WebSocket: its bounded, latest-wins queue, the
//                    stall deadline, OnOpen/OnMessage/OnClose
// Everything runs on the io thread unless a comment says otherwise.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

// After <utility>: Asio's awaitable.hpp uses std::exchange unincluded.
#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include "server/base/log.h"
#include "server/console/http_server.h"
#include "server/console/static_files.h"
#include "server/net/access.h"

namespace cvbar::console_internal {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using Request = http::request<http::string_body>;

// Lines a peer can cause: wrong tokens and refusals once a minute per peer
// address; other trouble (bad requests, timeouts, drops) a burst of 5, then
// one a minute.
constexpr int64_t kOncePerMinuteNs = 60'000'000'000;
constexpr int kPeerLogBurst = 5;
// After an error answer the connection is closed lingering: our side shut,
// what the client still sends read and dropped (at most kLingerBytes, at
// most kLingerS), so its unread request does not turn into a reset that
// loses the answer.
constexpr double kLingerS = 1.0;
constexpr size_t kLingerBytes = 256 * 1024;

std::string ErrorText(const beast::error_code& ec);  // "connection reset by peer"
std::string EndpointText(const tcp::endpoint& ep);   // "127.0.0.1:50312", "[::1]:7780"
std::chrono::steady_clock::duration Seconds(double s);

// ---- requests (http_request.cc) ----

// "/api/x?a=1&b=%20" -> path "/api/x", query {a: "1", b: " "}. '+' stays '+'
// (tokens may hold one). False: not origin-form ("http://h/x", "*"), or a
// bad percent escape.
bool ParseTarget(std::string_view target, std::string* path,
                 std::map<std::string, std::string>* query);
bool PercentDecode(std::string_view in, std::string* out);
// The token a request presents, in that order: `?token=` (then *from_query),
// `Authorization: Bearer`, the cookie cvbar_token. Empty: none.
std::string PresentedToken(const Request& req, const std::map<std::string, std::string>& query,
                           bool* from_query);
// Whether `token` may stand in a Set-Cookie value unquoted (RFC 6265
// cookie-octets).
bool CookieSafe(std::string_view token);
// DNS rebinding: without tokens only a loopback Host ("127.0.0.1:7780",
// "localhost", "[::1]:7780") is served. Cross-site requests: an Origin, when
// present, must name the Host ("http://" + Host). Empty: allowed; else why not.
std::string CheckHostAndOrigin(const Request& req, bool tokens);

// Decrements ConsoleCore::connections when it goes: one per open socket,
// moved from the HTTP session to its WebSocket on upgrade.
class ConnectionSlot {
 public:
  ConnectionSlot() = default;
  explicit ConnectionSlot(std::atomic<uint64_t>* count) : count_(count) { ++*count_; }
  ConnectionSlot(ConnectionSlot&& o) noexcept : count_(std::exchange(o.count_, nullptr)) {}
  ConnectionSlot& operator=(ConnectionSlot&&) = delete;
  ~ConnectionSlot() {
    if (count_) --*count_;
  }

 private:
  std::atomic<uint64_t>* count_ = nullptr;
};

// Lets a Reply be called from any thread, later: posted onto the io thread
// while the server runs, dropped afterwards. Shared with every Reply.
struct ReplyChannel {
  std::mutex mu;
  asio::io_context* io = nullptr;  // null once the server stopped
  template <typename F>
  void Post(F&& f) {
    std::lock_guard<std::mutex> lock(mu);
    if (io) asio::post(*io, std::forward<F>(f));
  }
};

struct RouteEntry {
  std::string method;
  std::string path;  // without the '*'
  bool prefix = false;
  Role min_role = Role::kRead;
  HttpHandler handler;
};

class HttpSession;
class WsSession;

struct ConsoleCore {
  explicit ConsoleCore(ConsoleServerOptions o)
      : options(std::move(o)), static_files(options.static_root) {}

  ConsoleServerOptions options;
  std::vector<RouteEntry> routes;  // set before Start()
  WsHandler* ws_handler = nullptr;
  StaticFiles static_files;
  std::shared_ptr<ReplyChannel> replies = std::make_shared<ReplyChannel>();

  // Counters (ConsoleServerStats); declared before `io` so that they outlive
  // handlers destroyed with it.
  std::atomic<uint64_t> connections{0}, ws_clients{0}, requests{0}, refused{0}, bad_requests{0},
      timed_out{0}, auth_failures{0}, forbidden{0}, ws_dropped{0}, ws_replaced{0}, bytes_sent{0};

  // io thread only: the live HTTP sessions (for Stop), sockets being refused.
  std::unordered_map<HttpSession*, std::weak_ptr<HttpSession>> http_sessions;
  size_t refusing = 0;
  uint64_t next_ws_id = 1;
  LogRateLimiter auth_logged{1, kOncePerMinuteNs}, denied_logged{1, kOncePerMinuteNs};
  LogRateLimiter trouble_logged{kPeerLogBurst, kOncePerMinuteNs};
  // Any thread, under ws_mu: the open WebSockets by client id.
  std::mutex ws_mu;
  std::unordered_map<uint64_t, std::shared_ptr<WsSession>> ws_sessions;

  asio::io_context io;
  tcp::acceptor acceptor{io};
  asio::steady_timer accept_retry{io};
  std::optional<asio::executor_work_guard<asio::io_context::executor_type>> work;
  std::thread thread;
  bool started = false;

  // True at most as the limiter allows for this peer address.
  bool MayLog(LogRateLimiter* limiter, const std::string& address);
  void Run();
  void DoAccept();
  void DoStop();
};

// One HTTP connection, from accept to close or upgrade (http_session.cc).
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(ConsoleCore* core, tcp::socket socket);
  ~HttpSession();
  void Start();     // serves requests
  void Refuse();    // over max_connections: 503, then closes
  void Shutdown();  // Stop(): closes at once

 private:
  enum class State { kIdle, kReading, kHandling, kWriting, kLingering, kClosed };
  void WaitRequest();
  void ReadRequest();
  void OnRead(beast::error_code ec);
  void Dispatch();
  void CallHandler(const RouteEntry& route, std::string path,
                   std::map<std::string, std::string> query, Role role);
  void ServeStatic(const std::string& path);
  void Upgrade(Role role);
  void OnReply(uint64_t seq, HttpResponse response);
  // The common headers of every answer: status, type, cache policy, nosniff,
  // the pending cookie, Connection; sets close_after_.
  void Prepare(http::response_header<>& h, int status, const std::string& content_type,
               const char* cache_control, bool close);
  void Answer(HttpResponse response, bool close);
  void AnswerError(int status, const std::string& message, bool close);
  template <typename Message>
  void Write(std::shared_ptr<Message> message);
  void OnWritten(beast::error_code ec, size_t bytes);
  void Linger();
  void Drain();
  void Arm(double seconds);
  void OnDeadline();
  void CloseNow();

  ConsoleCore* core_;
  tcp::socket socket_;
  std::optional<ConnectionSlot> slot_;  // none while refusing
  bool refusing_ = false;
  std::string peer_, peer_address_;
  asio::steady_timer timer_;
  uint64_t timer_gen_ = 0;
  State state_ = State::kIdle;
  bool first_ = true;          // no request yet: the wait counts as request time
  bool deadline_hit_ = false;  // a read cancelled by the request deadline
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  Request req_;
  bool head_ = false, keep_alive_ = false, close_after_ = false;
  std::string set_cookie_;         // for the answer: the ?token= cookie
  uint64_t reply_seq_ = 0;         // the Reply that may answer now
  std::shared_ptr<void> written_;  // the message being written
  std::array<char, 4096> drain_{};
  size_t drained_ = 0;
};

// One WebSocket client (ws_session.cc).
class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(ConsoleCore* core, tcp::socket socket, ConnectionSlot slot, std::string peer,
            std::string peer_address, Role role);
  void Accept(Request request);
  // Any thread: queues (or replaces by key), drops the client when over the bound.
  void Enqueue(WsMessage message);
  void Close();     // io thread: the close handshake (ConsoleServer::Close)
  void Teardown();  // io thread: OnClose (once, if opened), out of the table, socket closed

 private:
  struct Out {
    WsMessage message;
    size_t bytes = 0;
  };
  void OnAccept(beast::error_code ec);
  void Read();
  void OnRead(beast::error_code ec);
  void Kick();
  void OnWritten(beast::error_code ec, size_t bytes);
  void Drop(const char* why);  // io thread: for not reading; closes hard
  void Abort();                // io thread: closes the socket
  void StartClose();

  ConsoleCore* core_;
  websocket::stream<tcp::socket> ws_;
  ConnectionSlot slot_;
  const std::string peer_, peer_address_;
  const Role role_;
  const uint64_t id_;  // given at the upgrade; OnOpen only after the handshake
  beast::flat_buffer read_buffer_;
  asio::steady_timer stall_timer_;
  uint64_t write_gen_ = 0;
  Request upgrade_;         // the upgrade request, while the handshake runs
  Out in_flight_;           // io thread: the message being written (not replaceable)
  bool accepted_ = false;   // io thread: OnOpen called (OnClose owed)
  bool torn_down_ = false;  // io thread
  bool close_wanted_ = false, close_started_ = false;

  // Under mu_ (Enqueue runs on any thread).
  std::mutex mu_;
  bool open_ = false;  // accepted, not yet closed: Enqueue queues
  bool writing_ = false;
  bool kick_posted_ = false;
  std::list<Out> queue_;
  std::unordered_map<std::string, std::list<Out>::iterator> by_key_;
  size_t queued_bytes_ = 0;  // queue_ and in_flight_
  size_t in_flight_bytes_ = 0;
};

}  // namespace cvbar::console_internal
