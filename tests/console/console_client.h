// A blocking HTTP and WebSocket client for the console's tests (Boost.Beast
// over loopback): one request per connection, and a WebSocket that splits
// the console's messages into state (text) and images (binary: uint32 LE
// header length, JSON header, JPEG).
//
//   HttpAnswer a = HttpCall(port, "GET", "/api/info", "", "Bearer TOKEN");
//   ConsoleSocket ws(port, "Bearer TOKEN");
//   ws.Send(R"({"type":"watch","views":[{"camera":0}]})");
//   ConsoleMessage m = ws.Read();
#pragma once

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <cstdint>
#include <map>
#include <string>

namespace cvbar::test {

struct HttpAnswer {
  int status = 0;
  std::string content_type;
  std::string body;
  std::map<std::string, std::string> headers;
};

inline HttpAnswer HttpCall(int port, const std::string& method, const std::string& target,
                           const std::string& body = "", const std::string& authorization = "") {
  namespace beast = boost::beast;
  namespace http = beast::http;
  boost::asio::io_context io;
  beast::tcp_stream stream(io);
  stream.expires_after(std::chrono::seconds(20));
  stream.connect(boost::asio::ip::tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"),
                                                static_cast<uint16_t>(port)));
  http::request<http::string_body> req(http::string_to_verb(method), target, 11);
  req.set(http::field::host, "127.0.0.1");
  if (!authorization.empty()) req.set(http::field::authorization, authorization);
  if (!body.empty()) req.set(http::field::content_type, "application/json");
  req.body() = body;
  req.prepare_payload();
  http::write(stream, req);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(64 << 20);
  http::read(stream, buffer, parser);
  const auto& res = parser.get();
  HttpAnswer a;
  a.status = static_cast<int>(res.result_int());
  a.content_type = std::string(res[http::field::content_type]);
  for (const auto& f : res) a.headers[std::string(f.name_string())] = std::string(f.value());
  a.body = res.body();
  beast::error_code ec;
  stream.socket().shutdown(boost::asio::ip::tcp::socket::shutdown_both, ec);
  return a;
}

struct ConsoleMessage {
  bool binary = false;
  std::string text;    // state or error (text), or the image's JSON header
  std::string jpeg;    // binary: the image
};

class ConsoleSocket {
 public:
  ConsoleSocket(int port, const std::string& authorization) : ws_(io_) {
    namespace beast = boost::beast;
    beast::get_lowest_layer(ws_).connect(boost::asio::ip::tcp::endpoint(
        boost::asio::ip::make_address("127.0.0.1"), static_cast<uint16_t>(port)));
    ws_.set_option(beast::websocket::stream_base::decorator(
        [authorization](beast::websocket::request_type& req) {
          if (!authorization.empty()) req.set(beast::http::field::authorization, authorization);
        }));
    ws_.handshake("127.0.0.1", "/ws");
  }
  void Send(const std::string& text) {
    ws_.text(true);
    ws_.write(boost::asio::buffer(text));
  }
  ConsoleMessage Read() {
    boost::beast::flat_buffer buffer;
    ws_.read(buffer);
    const std::string bytes = boost::beast::buffers_to_string(buffer.data());
    ConsoleMessage m;
    m.binary = ws_.got_binary();
    if (!m.binary) {
      m.text = bytes;
      return m;
    }
    uint32_t n = 0;
    for (int k = 0; k < 4 && k < static_cast<int>(bytes.size()); ++k)
      n |= static_cast<uint32_t>(static_cast<uint8_t>(bytes[k])) << (8 * k);
    if (bytes.size() >= 4 + n) {
      m.text = bytes.substr(4, n);
      m.jpeg = bytes.substr(4 + n);
    }
    return m;
  }

 private:
  boost::asio::io_context io_;
  boost::beast::websocket::stream<boost::beast::tcp_stream> ws_;
};

}  // namespace cvbar::test
