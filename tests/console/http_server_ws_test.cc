// ConsoleServer's WebSocket, "/ws" (server/console/http_server.h), with
// Beast's client: text to the handler, Send from the handler and from the
// test thread, access on the upgrade, the message size limit, Close, Stop,
// latest-wins replacement for a client that does not read, and a client
// that never reads dropped while another keeps receiving.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "server/console/http_server.h"
#include "tests/console/console_client.h"

namespace cvbar {
namespace {

namespace http = consoletest::http;
namespace beast = consoletest::beast;
namespace websocket = consoletest::websocket;
using consoletest::WaitUntil;
using consoletest::WsClient;

constexpr char kReadToken[] = "read-token-0123456789";

// Records every call; echoes text back as "echo:TEXT" when it has a server.
class Recorder : public WsHandler {
 public:
  void OnOpen(uint64_t client, Role role) override {
    std::lock_guard<std::mutex> lock(mu);
    opened.push_back(client);
    roles.push_back(role);
  }
  void OnMessage(uint64_t client, const std::string& text) override {
    {
      std::lock_guard<std::mutex> lock(mu);
      messages.push_back(text);
    }
    if (server)
      server->Send(client,
                   WsMessage{false, std::make_shared<const std::string>("echo:" + text), ""});
  }
  void OnClose(uint64_t client) override {
    std::lock_guard<std::mutex> lock(mu);
    closed.push_back(client);
  }
  size_t Opened() {
    std::lock_guard<std::mutex> lock(mu);
    return opened.size();
  }
  size_t Closed() {
    std::lock_guard<std::mutex> lock(mu);
    return closed.size();
  }
  uint64_t Client(size_t i) {
    std::lock_guard<std::mutex> lock(mu);
    return opened.at(i);
  }

  ConsoleServer* server = nullptr;
  std::mutex mu;
  std::vector<uint64_t> opened, closed;
  std::vector<Role> roles;
  std::vector<std::string> messages;
};

WsMessage Binary(std::string bytes, std::string key = "") {
  return WsMessage{true, std::make_shared<const std::string>(std::move(bytes)), std::move(key)};
}

// `bytes` long, starting with the decimal `seq` and a space.
std::string Numbered(int seq, size_t bytes) {
  std::string s = std::to_string(seq) + " ";
  s.resize(bytes, 'x');
  return s;
}

TEST(ConsoleWs, TextInEchoAndBinaryOut) {
  Recorder rec;
  ConsoleServer server{ConsoleServerOptions{}};
  rec.server = &server;
  server.SetWsHandler(&rec);
  ASSERT_TRUE(server.Start().ok());
  WsClient c;
  ASSERT_FALSE(c.Connect(server.port()));
  ASSERT_TRUE(WaitUntil([&] { return rec.Opened() == 1; }));
  EXPECT_EQ(rec.roles[0], Role::kControl);
  EXPECT_EQ(server.stats().ws_clients, 1u);
  ASSERT_TRUE(c.WriteText("{\"type\":\"watch\",\"views\":[]}"));
  auto m = c.Read();
  ASSERT_TRUE(m);
  EXPECT_FALSE(m->binary);
  EXPECT_EQ(m->data, "echo:{\"type\":\"watch\",\"views\":[]}");
  const std::string jpeg("\xff\xd8\x00\x01 image", 10);
  server.Send(rec.Client(0), Binary(jpeg, "camera0"));
  m = c.Read();
  ASSERT_TRUE(m);
  EXPECT_TRUE(m->binary);
  EXPECT_EQ(m->data, jpeg);
  server.Send(12345, Binary("nobody"));  // unknown: ignored
  EXPECT_TRUE(c.Close());
  ASSERT_TRUE(WaitUntil([&] { return rec.Closed() == 1; }));
  EXPECT_EQ(rec.closed[0], rec.opened[0]);
  EXPECT_TRUE(WaitUntil([&] { return server.stats().ws_clients == 0; }));
  EXPECT_TRUE(WaitUntil([&] { return server.stats().connections == 0; }));
}

TEST(ConsoleWs, AccessOnTheUpgrade) {
  Recorder rec;
  ConsoleServerOptions o;
  Result<TokenTable> tokens = ParseTokens(std::string("read ") + kReadToken + "\n", "tokens");
  ASSERT_TRUE(tokens.ok());
  o.tokens = std::move(tokens).value();
  ConsoleServer server(o);
  server.SetWsHandler(&rec);
  ASSERT_TRUE(server.Start().ok());
  {
    WsClient c;
    http::response<http::string_body> res;
    EXPECT_TRUE(c.Connect(server.port(), "/ws", {}, 0, &res));
    EXPECT_EQ(res.result_int(), 401);
  }
  {
    WsClient c;
    EXPECT_FALSE(
        c.Connect(server.port(), "/ws", {{"Cookie", std::string("cvbar_token=") + kReadToken}}));
  }
  {
    WsClient c;
    EXPECT_FALSE(c.Connect(server.port(), std::string("/ws?token=") + kReadToken));
  }
  ASSERT_TRUE(WaitUntil([&] { return rec.Opened() == 2; }));
  EXPECT_EQ(rec.roles[0], Role::kRead);
  ASSERT_TRUE(WaitUntil([&] { return rec.Closed() == 2; }));
  EXPECT_EQ(server.stats().auth_failures, 1u);
  EXPECT_EQ(rec.Opened(), 2u);  // the refused upgrade never opened
}

TEST(ConsoleWs, OversizedMessageCloseAndStop) {
  Recorder rec;
  ConsoleServerOptions o;
  o.ws_max_message_bytes = 1024;
  ConsoleServer server(o);
  server.SetWsHandler(&rec);
  ASSERT_TRUE(server.Start().ok());
  WsClient big, closed_by_server, open_at_stop;
  ASSERT_FALSE(big.Connect(server.port()));
  ASSERT_FALSE(closed_by_server.Connect(server.port()));
  ASSERT_FALSE(open_at_stop.Connect(server.port()));
  ASSERT_TRUE(WaitUntil([&] { return rec.Opened() == 3; }));
  ASSERT_TRUE(big.WriteText(std::string(2000, 'a')));
  beast::error_code ec;
  EXPECT_FALSE(big.Read(5.0, &ec));  // the server fails the connection (1009)
  EXPECT_TRUE(ec);
  ASSERT_TRUE(WaitUntil([&] { return rec.Closed() == 1; }));
  EXPECT_TRUE(rec.messages.empty());
  server.Close(rec.Client(1));
  EXPECT_FALSE(closed_by_server.Read(5.0, &ec));
  EXPECT_EQ(ec, websocket::error::closed);
  ASSERT_TRUE(WaitUntil([&] { return rec.Closed() == 2; }));
  server.Stop();  // OnClose for the last one before Stop() returns
  EXPECT_EQ(rec.Closed(), 3u);
  std::set<uint64_t> closed(rec.closed.begin(), rec.closed.end());
  EXPECT_EQ(closed, std::set<uint64_t>(rec.opened.begin(), rec.opened.end()));
}

TEST(ConsoleWs, LatestWinsForAClientThatDoesNotRead) {
  Recorder rec;
  ConsoleServerOptions o;
  o.ws_queue_bytes = 1 << 20;
  o.ws_stall_timeout_s = 30;  // generous: this client reads, later
  ConsoleServer server(o);
  server.SetWsHandler(&rec);
  ASSERT_TRUE(server.Start().ok());
  WsClient c;
  ASSERT_FALSE(c.Connect(server.port(), "/ws", {}, /*rcvbuf=*/4096));
  ASSERT_TRUE(WaitUntil([&] { return rec.Opened() == 1; }));
  // 64 KiB frames of one key, far more than the sockets hold: once a write
  // is stuck, each new one replaces the one queued behind it.
  constexpr int kSent = 300;
  for (int i = 0; i < kSent; ++i)
    server.Send(rec.Client(0), Binary(Numbered(i, 64 << 10), "camera0"));
  EXPECT_GT(server.stats().ws_replaced, 0u);
  EXPECT_EQ(server.stats().ws_dropped, 0u);
  // Reading now: in order, fewer than sent, ending with the newest.
  int last = -1, received = 0;
  while (last != kSent - 1) {
    auto m = c.Read();
    ASSERT_TRUE(m) << "after " << received << " messages, last " << last;
    const int seq = std::stoi(m->data);
    EXPECT_GT(seq, last);
    last = seq;
    ++received;
  }
  EXPECT_LT(received, kSent);
  EXPECT_EQ(received + static_cast<int>(server.stats().ws_replaced), kSent);
}

TEST(ConsoleWs, AClientThatNeverReadsIsDroppedOthersKeepReceiving) {
  Recorder rec;
  ConsoleServerOptions o;
  o.ws_queue_bytes = 64 << 10;
  o.ws_stall_timeout_s = 0.5;
  ConsoleServer server(o);
  server.SetWsHandler(&rec);
  ASSERT_TRUE(server.Start().ok());
  WsClient reader, sleeper;
  ASSERT_FALSE(reader.Connect(server.port()));
  ASSERT_TRUE(WaitUntil([&] { return rec.Opened() == 1; }));
  ASSERT_FALSE(sleeper.Connect(server.port(), "/ws", {}, /*rcvbuf=*/4096));
  ASSERT_TRUE(WaitUntil([&] { return rec.Opened() == 2; }));
  const uint64_t good = rec.Client(0), bad = rec.Client(1);
  // Unkeyed 16 KiB messages to both, paced by the reader.
  int sent = 0;
  while (server.stats().ws_dropped == 0 && sent < 20000) {
    WsMessage m = Binary(Numbered(sent, 16 << 10));
    server.Send(bad, m);
    server.Send(good, std::move(m));
    auto got = reader.Read();
    ASSERT_TRUE(got) << "message " << sent;
    ASSERT_EQ(std::stoi(got->data), sent);
    ++sent;
  }
  EXPECT_EQ(server.stats().ws_dropped, 1u) << sent << " sent";
  ASSERT_TRUE(WaitUntil([&] { return rec.Closed() == 1; }));
  EXPECT_EQ(rec.closed[0], bad);
  // The reader goes on.
  for (int i = 0; i < 10; ++i) {
    server.Send(good, Binary(Numbered(sent + i, 100)));
    auto got = reader.Read();
    ASSERT_TRUE(got);
    EXPECT_EQ(std::stoi(got->data), sent + i);
  }
  EXPECT_EQ(server.stats().ws_clients, 1u);
  EXPECT_GT(server.stats().bytes_sent, static_cast<uint64_t>(sent) * (16 << 10));
}

TEST(ConsoleWs, AStalledWriteDropsTheClient) {
  Recorder rec;
  ConsoleServerOptions o;
  o.ws_queue_bytes = 1 << 20;  // never reached: one key, replaced in place
  o.ws_stall_timeout_s = 0.3;
  ConsoleServer server(o);
  server.SetWsHandler(&rec);
  ASSERT_TRUE(server.Start().ok());
  WsClient sleeper;
  ASSERT_FALSE(sleeper.Connect(server.port(), "/ws", {}, /*rcvbuf=*/4096));
  ASSERT_TRUE(WaitUntil([&] { return rec.Opened() == 1; }));
  const WsMessage m = Binary(std::string(64 << 10, 'z'), "camera0");
  EXPECT_TRUE(WaitUntil([&] {
    server.Send(rec.Client(0), m);
    return server.stats().ws_dropped == 1;
  }));
  ASSERT_TRUE(WaitUntil([&] { return rec.Closed() == 1; }));
  EXPECT_GT(server.stats().ws_replaced, 0u);
  EXPECT_EQ(server.stats().ws_clients, 0u);
}

}  // namespace
}  // namespace cvbar
