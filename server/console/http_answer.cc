// HttpSession's answers (http_internal.h): JSON and handler responses,
// static files streamed from their descriptor (file_body), the write with
// its deadline, and the lingering close after an error.
#include <algorithm>
#include <memory>
#include <string>
#include <utility>

#include "server/base/log.h"
#include "server/console/http_internal.h"

namespace cvbar::console_internal {
namespace {

bool HeaderSafe(const std::string& s) {
  return s.find_first_of("\r\n") == std::string::npos && s.find('\0') == std::string::npos;
}

}  // namespace

void HttpSession::Prepare(http::response_header<>& h, int status, const std::string& content_type,
                          const char* cache_control, bool close) {
  h.version(req_.version() == 10 ? 10 : 11);
  h.result(status >= 100 && status <= 599 ? static_cast<unsigned>(status) : 500u);
  h.set(http::field::content_type, content_type);
  h.set(http::field::cache_control, cache_control);
  h.set("X-Content-Type-Options", "nosniff");
  if (!set_cookie_.empty()) h.set(http::field::set_cookie, set_cookie_);
  close_after_ = close || !keep_alive_;
  h.set(http::field::connection, close_after_ ? "close" : "keep-alive");
}

void HttpSession::AnswerError(int status, const std::string& message, bool close) {
  Answer(JsonError(status, message), close);
}

void HttpSession::Answer(HttpResponse response, bool close) {
  auto res = std::make_shared<http::response<http::string_body>>();
  Prepare(*res, response.status, response.content_type, "no-store", close);
  for (const auto& [name, value] : response.headers)
    if (!name.empty() && HeaderSafe(name) && HeaderSafe(value)) res->set(name, value);
  const size_t bytes = response.body.size();
  if (!head_) res->body() = std::move(response.body);
  res->content_length(bytes);
  ++core_->requests;
  Write(std::move(res));
}

void HttpSession::ServeStatic(const std::string& path) {
  StaticFile file = core_->static_files.Open(path);
  if (file.status != 200) {
    if (file.status == 400) ++core_->bad_requests;
    return AnswerError(file.status, file.error, /*close=*/false);
  }
  if (head_) {
    auto res = std::make_shared<http::response<http::empty_body>>();
    Prepare(*res, 200, file.content_type, "no-cache", /*close=*/false);
    res->content_length(file.size);
    ++core_->requests;
    return Write(std::move(res));
  }
  auto res = std::make_shared<http::response<http::file_body>>();
  Prepare(*res, 200, file.content_type, "no-cache", /*close=*/false);
  beast::file f;
  f.native_handle(file.release_fd());
  beast::error_code ec;
  res->body().reset(std::move(f), ec);
  if (ec) return AnswerError(500, "cannot read the file", /*close=*/false);
  res->content_length(file.size);
  ++core_->requests;
  Write(std::move(res));
}

template <typename Message>
void HttpSession::Write(std::shared_ptr<Message> message) {
  state_ = State::kWriting;
  Arm(std::max(core_->options.request_timeout_s, core_->options.idle_timeout_s));
  Message& m = *message;
  written_ = std::move(message);  // alive until the write ends
  http::async_write(socket_, m,
                    [self = shared_from_this()](const beast::error_code& ec, size_t bytes) {
                      self->OnWritten(ec, bytes);
                    });
}

void HttpSession::OnWritten(beast::error_code ec, size_t bytes) {
  if (state_ != State::kWriting) return;
  core_->bytes_sent += bytes;
  written_.reset();
  if (ec) return CloseNow();
  if (close_after_) return Linger();
  WaitRequest();
}

void HttpSession::Linger() {
  state_ = State::kLingering;
  beast::error_code ec;
  socket_.shutdown(tcp::socket::shutdown_send, ec);
  Arm(kLingerS);
  drained_ = 0;
  Drain();
}

void HttpSession::Drain() {
  socket_.async_read_some(asio::buffer(drain_),
                          [self = shared_from_this()](const beast::error_code& ec, size_t n) {
                            if (self->state_ != State::kLingering) return;
                            self->drained_ += n;
                            if (ec || self->drained_ > kLingerBytes) return self->CloseNow();
                            self->Drain();
                          });
}

}  // namespace cvbar::console_internal
