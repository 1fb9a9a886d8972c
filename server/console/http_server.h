// ConsoleServer: the operator console's HTTP and WebSocket face (module
// server/console, target cvbar_console), on Boost.Beast.
//
// It serves the static pages (StaticFiles, static_files.h) at "/", the JSON
// routes the console registers (Route), and one WebSocket endpoint, "/ws",
// over which live state and camera images are pushed (Send). It knows
// nothing about tracking: console.h wires it to the daemon.
//
// Threading: one io_context thread owns every socket and timer. Handlers are
// called on it and must not block: slow work (a teach, a calibration) is
// handed elsewhere and answered later through the Reply, which may be called
// once, from any thread. Send() and Close() may be called from any thread.
//
// Access (server/net/access.h): without a token table every client is
// `control` (Start() refuses a non-loopback bind then). With one, a request
// presents its token as `?token=TOKEN` (the answer then sets the cookie
// `cvbar_token`, HttpOnly, SameSite=Strict, Path=/, so that the page's later
// requests and its WebSocket carry it; the handler never sees the token in
// its query), as `Authorization: Bearer TOKEN`, or as that cookie -- the
// first of these present is the one checked. No token or a wrong one: 401
// (with `WWW-Authenticate: Bearer`); a route above the token's role: 403;
// both counted, never logged more than once a minute per peer address.
// Static files and "/ws" need `read`; the upgrade is checked before the
// WebSocket handshake. Against other web pages the operator's browser
// opens: a request whose Origin header is not "http://" + its Host is 403
// (cross-site POSTs and WebSockets), and without tokens only a loopback
// Host (127.0.0.1, localhost, [::1]) is served (DNS rebinding).
//
// Limits, so that no client can cost the daemon more than a bound:
//   - max_connections sockets (HTTP and WebSocket together); one more is
//     answered 503 and closed (beyond max_connections such refusals at once,
//     closed unanswered);
//   - a request's header is at most max_header_bytes (431), its body at
//     most max_body_bytes (413, from Content-Length before any body is
//     read, or as chunks arrive); a malformed request gets 400; these close
//     the connection (lingering: what the client still sends is read and
//     dropped for up to a second, so that it sees the answer);
//   - a whole request must arrive within request_timeout_s of its first byte
//     (slowloris: 408 and closed; on a fresh connection the time counts from
//     the accept), an idle keep-alive connection is closed after
//     idle_timeout_s; a handler that has not replied within idle_timeout_s
//     is answered 503 for and the connection closed (its later Reply is a
//     no-op), and an answer must be taken by the client within
//     max(request_timeout_s, idle_timeout_s);
//   - a WebSocket client's outgoing queue holds at most ws_queue_bytes (the
//     message being written included); a message with a key replaces a
//     queued, unsent one of the same key in its place (latest wins: a slow
//     browser sees fewer frames, never older ones; the message being
//     written is not replaced); when the queue is still over its bound, or
//     a write has not finished for ws_stall_timeout_s, the client is dropped
//     (ws_dropped, OnClose). Send() does this accounting itself, on the
//     caller's thread, so a busy io thread never piles up messages;
//   - an incoming WebSocket message is at most ws_max_message_bytes (larger:
//     the connection is failed, close code 1009); a silent WebSocket gets a
//     ping after idle_timeout_s / 2 and is closed after idle_timeout_s; the
//     opening and closing handshakes take at most request_timeout_s.
// So the console's memory is at most about
//   max_connections * (max_header_bytes + max_body_bytes + ws_queue_bytes
//                      + ws_max_message_bytes)
// plus one handler answer and a 16 KiB read buffer per connection (32 *
// (8 KiB + 64 KiB + 4 MiB + 16 KiB) = 131 MiB with the defaults), whatever
// the number of browsers. Static files are streamed from their descriptor
// (static_files.h), a few KiB at a time.
//
//   ConsoleServer server(options);
//   server.Route("GET", "/api/info", Role::kRead, [](const HttpRequest& r, Reply reply) {
//     reply(JsonResponse(200, "{...}"));
//   });
//   server.SetWsHandler(&handler);
//   CVBAR_RETURN_IF_ERROR(server.Start());
//   server.Send(client, WsMessage{.binary = true, .data = jpeg, .key = "camera0"});
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "server/base/status.h"
#include "server/net/access.h"

namespace cvbar {

struct HttpRequest {
  std::string method;  // "GET", "POST", ...
  std::string path;    // percent-decoded, no query: "/api/teach"
  // Percent-decoded ('+' stays '+': tokens may hold one); a key given twice:
  // the last; never `token` (taken by access control).
  std::map<std::string, std::string> query;
  std::string body;         // at most max_body_bytes
  Role role = Role::kNone;  // of the presented token (kControl: no tokens)
  std::string peer;         // "127.0.0.1:50312", for messages
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;  // extra ones
};
// {"error": message} with that status, JSON-escaped.
HttpResponse JsonError(int status, const std::string& message);
inline HttpResponse JsonResponse(int status, std::string json) {
  return HttpResponse{status, "application/json", std::move(json), {}};
}

// Answers a request; callable once, from any thread.
using Reply = std::function<void(HttpResponse)>;
using HttpHandler = std::function<void(const HttpRequest&, Reply)>;

struct WsMessage {
  bool binary = false;
  std::shared_ptr<const std::string> data;  // shared: one encoding for every client
  // Non-empty: replaces a queued, not yet sent message of the same key.
  std::string key;
};

class WsHandler {
 public:
  virtual ~WsHandler() = default;
  // io thread; client ids are never reused within a server's life.
  virtual void OnOpen(uint64_t client, Role role) = 0;
  virtual void OnMessage(uint64_t client, const std::string& text) = 0;
  virtual void OnClose(uint64_t client) = 0;
};

struct ConsoleServerOptions {
  std::string bind = "127.0.0.1";
  int port = 0;                      // 0: any free port (port() tells)
  std::string static_root;           // folder served at "/" ("/" -> index.html); empty: none
  std::optional<TokenTable> tokens;  // none: every client is control (loopback binds only)
  int max_connections = 32;
  size_t max_header_bytes = 8 * 1024;
  size_t max_body_bytes = 64 * 1024;
  double request_timeout_s = 10.0;
  double idle_timeout_s = 30.0;
  size_t ws_queue_bytes = 4 * 1024 * 1024;
  double ws_stall_timeout_s = 2.0;
  size_t ws_max_message_bytes = 16 * 1024;
};

struct ConsoleServerStats {
  uint64_t connections = 0;    // open sockets now
  uint64_t ws_clients = 0;     // open WebSockets now
  uint64_t requests = 0;       // HTTP requests answered
  uint64_t refused = 0;        // over max_connections
  uint64_t bad_requests = 0;   // 400, 413, 431
  uint64_t timed_out = 0;      // 408 and idle closes
  uint64_t auth_failures = 0;  // 401
  uint64_t forbidden = 0;      // 403
  uint64_t ws_dropped = 0;     // WebSocket clients dropped for not reading
  uint64_t ws_replaced = 0;    // queued messages replaced by a newer one of their key
  uint64_t bytes_sent = 0;     // HTTP and WebSocket
};

class ConsoleServer {
 public:
  explicit ConsoleServer(ConsoleServerOptions options);
  ~ConsoleServer();  // Stop()s
  ConsoleServer(const ConsoleServer&) = delete;
  ConsoleServer& operator=(const ConsoleServer&) = delete;

  // Before Start(). `path` is exact ("/api/info") or a prefix ending in '*'
  // ("/api/calib/*"); an exact path wins, then the longest prefix. A request
  // to a known path with another method gets 405 (HEAD is not GET here); an
  // unknown path under /api/ gets 404; anything else is a static file (GET
  // and HEAD).
  void Route(const std::string& method, const std::string& path, Role min_role,
             HttpHandler handler);
  void SetWsHandler(WsHandler* handler);  // before Start(); outlives the server

  // Binds and starts the io thread; once per server. Errors: an option
  // (INVALID_ARGUMENT naming it, "console.max_connections: ..."), the
  // address ("console.bind '10.0.0.1' needs network.token_file"), a port in
  // use (UNAVAILABLE), a second Start (FAILED_PRECONDITION).
  Status Start();
  void Stop();  // closes every socket, joins the io thread; idempotent
  int port() const { return port_.load(); }

  // Any thread. Unknown or closed clients are ignored.
  void Send(uint64_t client, WsMessage message);
  void Close(uint64_t client);
  ConsoleServerStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::atomic<int> port_{0};
};

}  // namespace cvbar
