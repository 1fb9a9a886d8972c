// Test clients of the console's server (server/console/http_server.h), on
// Beast's own client API: HttpClient (one TCP connection; raw bytes out, so
// that no client library normalises a hostile path, and parsed responses
// in), WsClient (a WebSocket), and WaitUntil. Every wait is bounded (5 s
// unless told): a test that hangs fails instead.
// (Shared by http_server_test.cc and http_server_ws_test.cc.)
#pragma once

#include <sys/socket.h>

#include <chrono>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <utility>

// After <utility>: Asio's awaitable.hpp uses std::exchange unincluded.
#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

namespace cvbar::consoletest {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;
using Response = http::response<http::string_body>;

inline bool WaitUntil(const std::function<bool()>& cond, double timeout_s = 5.0) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (!cond()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

// Runs the io_context until `done` or `timeout_s`; on a timeout cancels
// what is pending (`cancel`) and lets it finish. True: done in time.
inline bool RunFor(asio::io_context& io, const bool& done, double timeout_s,
                   const std::function<void()>& cancel) {
  io.restart();
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (!done && std::chrono::steady_clock::now() < end) io.run_for(std::chrono::milliseconds(10));
  if (done) return true;
  cancel();
  io.restart();
  io.run();
  return false;
}

class HttpClient {
 public:
  explicit HttpClient(int port, int rcvbuf = 0) {
    beast::error_code ec;
    socket_.open(tcp::v4(), ec);
    if (rcvbuf > 0)
      ::setsockopt(socket_.native_handle(), SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
    socket_.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), static_cast<uint16_t>(port)),
                    ec);
    connected_ = !ec;
  }
  bool connected() const { return connected_; }

  bool Write(std::string_view bytes) {
    beast::error_code ec;
    asio::write(socket_, asio::buffer(bytes.data(), bytes.size()), ec);
    return !ec;
  }
  // The next response; nullopt on a timeout, end of stream or a parse error
  // (*error says which). `head`: the answer to a HEAD (no body follows).
  std::optional<Response> Read(double timeout_s = 5.0, beast::error_code* error = nullptr,
                               bool head = false) {
    http::response_parser<http::string_body> parser;
    parser.skip(head);
    parser.body_limit(64u << 20);
    bool done = false;
    beast::error_code ec;
    http::async_read(socket_, buffer_, parser, [&](const beast::error_code& e, size_t) {
      ec = e;
      done = true;
    });
    if (!RunFor(io_, done, timeout_s, [this] { socket_.cancel(); })) ec = asio::error::timed_out;
    if (error) *error = ec;
    if (ec) return std::nullopt;
    return parser.release();
  }
  // A request with Host: 127.0.0.1 and `headers` ("Name: value\r\n" lines).
  std::optional<Response> Request(const std::string& method, const std::string& target,
                                  const std::string& headers = "", const std::string& body = "") {
    std::string raw = method + " " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n" + headers;
    if (!body.empty() || method == "POST")
      raw += "Content-Length: " + std::to_string(body.size()) + "\r\n";
    raw += "\r\n" + body;
    if (!Write(raw)) return std::nullopt;
    return Read();
  }
  // True when the server closes the connection within `timeout_s` (what
  // arrives before is read and dropped).
  bool ClosedByServer(double timeout_s = 5.0) {
    for (;;) {
      char buf[4096];
      bool done = false;
      beast::error_code ec;
      socket_.async_read_some(asio::buffer(buf), [&](const beast::error_code& e, size_t) {
        ec = e;
        done = true;
      });
      if (!RunFor(io_, done, timeout_s, [this] { socket_.cancel(); })) return false;
      if (ec) return ec != asio::error::operation_aborted;
    }
  }

 private:
  asio::io_context io_;
  tcp::socket socket_{io_};
  beast::flat_buffer buffer_;
  bool connected_ = false;
};

class WsClient {
 public:
  // Connects and upgrades; `headers` are added to the upgrade request.
  // *response (when given): the server's answer to the upgrade.
  beast::error_code Connect(int port, const std::string& target = "/ws",
                            std::vector<std::pair<std::string, std::string>> headers = {},
                            int rcvbuf = 0, http::response<http::string_body>* response = nullptr) {
    beast::error_code ec;
    auto& sock = beast::get_lowest_layer(ws_);
    sock.open(tcp::v4(), ec);
    if (rcvbuf > 0)
      ::setsockopt(sock.native_handle(), SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
    sock.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), static_cast<uint16_t>(port)),
                 ec);
    if (ec) return ec;
    ws_.set_option(websocket::stream_base::decorator([headers](websocket::request_type& req) {
      for (const auto& [name, value] : headers) req.set(name, value);
    }));
    http::response<http::string_body> res;
    bool done = false;
    ws_.async_handshake(res, "127.0.0.1:" + std::to_string(port), target,
                        [&](const beast::error_code& e) {
                          ec = e;
                          done = true;
                        });
    if (!RunFor(io_, done, 5.0, [this] { Abort(); })) ec = asio::error::timed_out;
    if (response) *response = std::move(res);
    return ec;
  }
  struct Message {
    bool binary = false;
    std::string data;
  };
  // The next message; nullopt on a timeout, a close or an error (*error).
  std::optional<Message> Read(double timeout_s = 5.0, beast::error_code* error = nullptr) {
    beast::flat_buffer buffer;
    bool done = false;
    beast::error_code ec;
    ws_.async_read(buffer, [&](const beast::error_code& e, size_t) {
      ec = e;
      done = true;
    });
    if (!RunFor(io_, done, timeout_s, [this] { Abort(); })) ec = asio::error::timed_out;
    if (error) *error = ec;
    if (ec) return std::nullopt;
    return Message{ws_.got_binary(), beast::buffers_to_string(buffer.data())};
  }
  bool WriteText(const std::string& text) {
    ws_.text(true);
    bool done = false;
    beast::error_code ec;
    ws_.async_write(asio::buffer(text), [&](const beast::error_code& e, size_t) {
      ec = e;
      done = true;
    });
    return RunFor(io_, done, 5.0, [this] { Abort(); }) && !ec;
  }
  bool Close() {
    bool done = false;
    beast::error_code ec;
    ws_.async_close(websocket::close_code::normal, [&](const beast::error_code& e) {
      ec = e;
      done = true;
    });
    return RunFor(io_, done, 5.0, [this] { Abort(); }) && !ec;
  }
  void Abort() {
    beast::error_code ec;
    beast::get_lowest_layer(ws_).close(ec);
  }

 private:
  asio::io_context io_;
  websocket::stream<tcp::socket> ws_{io_};
};

}  // namespace cvbar::consoletest
