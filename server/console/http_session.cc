// HttpSession (http_internal.h): one HTTP connection of the console. Its
// states: kIdle (waiting for a request's first byte: request_timeout_s on a
// fresh connection, idle_timeout_s between keep-alive requests), kReading
// (the whole request within request_timeout_s, parsed with the header and
// body limits), kHandling (a route's Reply pending, at most idle_timeout_s),
// kWriting (the answer within idle_timeout_s), kLingering (an error's close),
// kClosed. One timer covers whichever state the session is in.
#include <algorithm>
#include <exception>
#include <memory>
#include <string>
#include <utility>

#include "server/base/log.h"
#include "server/console/http_internal.h"

namespace cvbar::console_internal {

HttpSession::HttpSession(ConsoleCore* core, tcp::socket socket)
    : core_(core),
      socket_(std::move(socket)),
      timer_(core->io),
      // A header and a read's worth beyond it; bodies go to the parser's string.
      buffer_(core->options.max_header_bytes + 16 * 1024) {
  beast::error_code ec;
  const tcp::endpoint ep = socket_.remote_endpoint(ec);
  peer_ = ec ? "unknown peer" : EndpointText(ep);
  peer_address_ = ec ? "unknown" : ep.address().to_string();
}

HttpSession::~HttpSession() {
  core_->http_sessions.erase(this);
  if (refusing_) --core_->refusing;
}

void HttpSession::Start() {
  core_->http_sessions[this] = weak_from_this();
  slot_.emplace(&core_->connections);
  WaitRequest();
}

void HttpSession::Refuse() {
  core_->http_sessions[this] = weak_from_this();
  refusing_ = true;
  ++core_->refusing;
  if (core_->MayLog(&core_->trouble_logged, peer_address_))
    CVBAR_LOG(kWarn, "console", "%s refused: %d connections open", peer_.c_str(),
              core_->options.max_connections);
  AnswerError(
      503,
      "the console is full (" + std::to_string(core_->options.max_connections) + " connections)",
      /*close=*/true);
}

void HttpSession::Shutdown() { CloseNow(); }

void HttpSession::CloseNow() {
  state_ = State::kClosed;
  ++timer_gen_;
  timer_.cancel();
  beast::error_code ec;
  socket_.close(ec);
}

void HttpSession::Arm(double seconds) {
  const uint64_t gen = ++timer_gen_;
  timer_.expires_after(Seconds(seconds));
  timer_.async_wait([self = shared_from_this(), gen](const beast::error_code& ec) {
    if (!ec && gen == self->timer_gen_) self->OnDeadline();
  });
}

void HttpSession::OnDeadline() {
  switch (state_) {
    case State::kIdle:
      ++core_->timed_out;
      CloseNow();
      break;
    case State::kReading: {
      ++core_->timed_out;
      deadline_hit_ = true;  // OnRead answers 408
      beast::error_code ec;
      socket_.cancel(ec);
      break;
    }
    case State::kHandling:
      CVBAR_LOG(kWarn, "console", "%s %s: no answer within %.1f s",
                std::string(req_.method_string()).c_str(),
                LogEscape(std::string(req_.target())).c_str(), core_->options.idle_timeout_s);
      AnswerError(503, "no answer within the console's time", /*close=*/true);
      break;
    case State::kWriting:
      ++core_->timed_out;
      CloseNow();
      break;
    case State::kLingering:
    case State::kClosed:
      CloseNow();
      break;
  }
}

void HttpSession::WaitRequest() {
  state_ = State::kIdle;
  deadline_hit_ = false;
  parser_.emplace();
  parser_->header_limit(static_cast<std::uint32_t>(core_->options.max_header_bytes));
  parser_->body_limit(core_->options.max_body_bytes);
  if (buffer_.size() > 0) {  // a pipelined request is here already
    ReadRequest();
    return;
  }
  // A fresh connection's wait counts as its first request's time.
  Arm(first_ ? core_->options.request_timeout_s : core_->options.idle_timeout_s);
  socket_.async_wait(tcp::socket::wait_read,
                     [self = shared_from_this()](const beast::error_code& ec) {
                       if (self->state_ != State::kIdle) return;
                       if (ec) return self->CloseNow();
                       self->ReadRequest();
                     });
}

void HttpSession::ReadRequest() {
  state_ = State::kReading;
  if (!first_) Arm(core_->options.request_timeout_s);  // from its first byte
  first_ = false;
  http::async_read(
      socket_, buffer_, *parser_,
      [self = shared_from_this()](const beast::error_code& ec, size_t) { self->OnRead(ec); });
}

void HttpSession::OnRead(beast::error_code ec) {
  if (state_ != State::kReading) return;  // closed meanwhile
  if (ec && deadline_hit_) {
    if (core_->MayLog(&core_->trouble_logged, peer_address_))
      CVBAR_LOG(kInfo, "console", "%s: request not complete within %.1f s (408)", peer_.c_str(),
                core_->options.request_timeout_s);
    AnswerError(408, "request not complete in time", /*close=*/true);
    return;
  }
  // The client closed, or the socket failed: nothing to answer.
  if (ec == http::error::end_of_stream ||
      (ec && ec.category() != make_error_code(http::error::header_limit).category())) {
    CloseNow();
    return;
  }
  if (ec) {
    int status = 400;
    std::string what = "malformed request (" + ErrorText(ec) + ")";
    if (ec == http::error::header_limit) {
      status = 431;
      what = "request header over " + std::to_string(core_->options.max_header_bytes) + " bytes";
    } else if (ec == http::error::body_limit) {
      status = 413;
      what = "request body over " + std::to_string(core_->options.max_body_bytes) + " bytes";
    }
    ++core_->bad_requests;
    if (core_->MayLog(&core_->trouble_logged, peer_address_))
      CVBAR_LOG(kInfo, "console", "%s: %s (%d)", peer_.c_str(), what.c_str(), status);
    AnswerError(status, what, /*close=*/true);
    return;
  }
  Dispatch();
}

void HttpSession::Dispatch() {
  req_ = parser_->release();
  state_ = State::kHandling;
  head_ = req_.method() == http::verb::head;
  keep_alive_ = req_.keep_alive();
  set_cookie_.clear();
  std::string path;
  std::map<std::string, std::string> query;
  if (!ParseTarget(std::string_view(req_.target().data(), req_.target().size()), &path, &query)) {
    ++core_->bad_requests;
    AnswerError(400, "bad request target", /*close=*/true);
    return;
  }
  const bool tokens = core_->options.tokens.has_value();
  if (const std::string why = CheckHostAndOrigin(req_, tokens); !why.empty()) {
    ++core_->forbidden;
    if (core_->MayLog(&core_->denied_logged, peer_address_))
      CVBAR_LOG(kWarn, "console", "%s: %s (further refusals to %s: once a minute)", peer_.c_str(),
                why.c_str(), peer_address_.c_str());
    AnswerError(403, why, /*close=*/false);
    return;
  }
  Role role = Role::kControl;  // no tokens: everyone
  if (tokens) {
    bool from_query = false;
    const std::string token = PresentedToken(req_, query, &from_query);
    query.erase("token");  // handlers never see a secret
    const AccessToken* match = token.empty() ? nullptr : MatchToken(*core_->options.tokens, token);
    if (match == nullptr) {
      ++core_->auth_failures;
      if (core_->MayLog(&core_->auth_logged, peer_address_))
        CVBAR_LOG(kWarn, "console", "%s: %s (further failures from %s: once a minute)",
                  peer_.c_str(), token.empty() ? "no token" : "wrong token", peer_address_.c_str());
      HttpResponse r =
          JsonError(401, token.empty() ? "this console needs a token (?token=TOKEN once, "
                                         "or Authorization: Bearer TOKEN)"
                                       : "token not accepted");
      r.headers.emplace_back("WWW-Authenticate", "Bearer");
      Answer(std::move(r), /*close=*/false);
      return;
    }
    role = match->role;
    if (from_query && CookieSafe(token))
      set_cookie_ = "cvbar_token=" + token + "; HttpOnly; SameSite=Strict; Path=/";
  }
  auto refuse = [&](const std::string& what) {
    ++core_->forbidden;
    if (core_->MayLog(&core_->denied_logged, peer_address_))
      CVBAR_LOG(kWarn, "console",
                "%s: %s refused to role %s (further refusals to %s: once a "
                "minute)",
                peer_.c_str(), LogEscape(what).c_str(), RoleName(role), peer_address_.c_str());
    AnswerError(403, what + " needs a higher role than " + RoleName(role), /*close=*/false);
  };

  if (path == "/ws") {
    if (core_->ws_handler == nullptr) return AnswerError(404, "no WebSocket here", false);
    if (!websocket::is_upgrade(req_)) {
      HttpResponse r = JsonError(426, "/ws is a WebSocket (GET with Upgrade: websocket)");
      r.headers.emplace_back("Upgrade", "websocket");
      return Answer(std::move(r), /*close=*/false);
    }
    if (role < Role::kRead) return refuse("/ws");
    return Upgrade(role);
  }

  const std::string method(req_.method_string());
  const RouteEntry* found = nullptr;
  size_t best = 0;
  std::string allow;
  for (const RouteEntry& r : core_->routes) {
    const bool match = r.prefix ? path.compare(0, r.path.size(), r.path) == 0 : path == r.path;
    if (!match) continue;
    if (r.method != method) {
      if (allow.find(r.method) == std::string::npos)
        allow += (allow.empty() ? "" : ", ") + r.method;
      continue;
    }
    const size_t score = r.prefix ? r.path.size() : std::string::npos;  // exact wins
    if (found == nullptr || score > best) found = &r, best = score;
  }
  if (found != nullptr) {
    if (role < found->min_role) return refuse(method + " " + path);
    return CallHandler(*found, std::move(path), std::move(query), role);
  }
  if (!allow.empty()) {
    HttpResponse r = JsonError(405, method + " not allowed on " + path + " (" + allow + ")");
    r.headers.emplace_back("Allow", allow);
    return Answer(std::move(r), /*close=*/false);
  }
  if (path == "/api" || path.rfind("/api/", 0) == 0)
    return AnswerError(404, "no route " + path, /*close=*/false);
  if (req_.method() != http::verb::get && !head_) {
    HttpResponse r = JsonError(405, method + " not allowed on static files (GET, HEAD)");
    r.headers.emplace_back("Allow", "GET, HEAD");
    return Answer(std::move(r), /*close=*/false);
  }
  if (role < Role::kRead) return refuse(path);
  ServeStatic(path);
}

void HttpSession::CallHandler(const RouteEntry& route, std::string path,
                              std::map<std::string, std::string> query, Role role) {
  HttpRequest request{std::string(req_.method_string()),
                      std::move(path),
                      std::move(query),
                      std::move(req_.body()),
                      role,
                      peer_};
  const uint64_t seq = ++reply_seq_;
  Arm(core_->options.idle_timeout_s);  // the handler's time to answer
  auto once = std::make_shared<std::atomic<bool>>(false);
  Reply reply = [weak = weak_from_this(), channel = core_->replies, once,
                 seq](HttpResponse response) {
    if (once->exchange(true)) return;
    channel->Post([weak, seq, response = std::move(response)]() mutable {
      if (auto self = weak.lock()) self->OnReply(seq, std::move(response));
    });
  };
  try {
    route.handler(request, std::move(reply));
  } catch (const std::exception& e) {  // handlers do not throw; belt and braces
    CVBAR_LOG(kError, "console", "%s %s threw: %s", request.method.c_str(),
              LogEscape(request.path).c_str(), e.what());
    OnReply(seq, JsonError(500, "the handler failed"));
  } catch (...) {
    OnReply(seq, JsonError(500, "the handler failed"));
  }
}

void HttpSession::OnReply(uint64_t seq, HttpResponse response) {
  if (state_ != State::kHandling || seq != reply_seq_) return;  // late: answered or closed
  Answer(std::move(response), /*close=*/false);
}

void HttpSession::Upgrade(Role role) {
  state_ = State::kClosed;  // the socket is the WebSocket's now
  ++timer_gen_;
  timer_.cancel();
  auto ws = std::make_shared<WsSession>(core_, std::move(socket_), std::move(*slot_), peer_,
                                        peer_address_, role);
  slot_.reset();
  ws->Accept(std::move(req_));
}

}  // namespace cvbar::console_internal
