// ConsoleServer's limits (server/console/http_server.h) over real sockets:
// oversized headers (431) and bodies (413), malformed requests (400), a
// slowloris request (408 while other clients are served), idle
// connections, max_connections (503), and Replies: from another thread,
// twice, never (503 once the handler's time is up), after the server is gone.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "server/console/http_server.h"
#include "tests/console/console_client.h"

namespace cvbar {
namespace {

namespace http = consoletest::http;
using consoletest::HttpClient;
using consoletest::WaitUntil;

std::unique_ptr<ConsoleServer> Serve(ConsoleServerOptions o) {
  auto server = std::make_unique<ConsoleServer>(std::move(o));
  server->Route("GET", "/api/info", Role::kRead,
                [](const HttpRequest&, Reply reply) { reply(JsonResponse(200, "{}")); });
  server->Route("POST", "/api/set", Role::kControl, [](const HttpRequest& r, Reply reply) {
    reply(JsonResponse(200, std::to_string(r.body.size())));
  });
  CVBAR_CHECK(server->Start().ok());
  return server;
}

TEST(ConsoleLimits, HeaderBodyAndMalformed) {
  ConsoleServerOptions o;
  o.max_header_bytes = 1024;
  o.max_body_bytes = 4096;
  auto server = Serve(o);
  {
    HttpClient c(server->port());
    ASSERT_TRUE(c.Write("GET /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Pad: " +
                        std::string(2000, 'a') + "\r\n\r\n"));
    auto r = c.Read();
    ASSERT_TRUE(r);
    EXPECT_EQ(r->result_int(), 431);
    EXPECT_TRUE(c.ClosedByServer());
  }
  {
    // Refused from its Content-Length, before any of the body is taken.
    HttpClient c(server->port());
    ASSERT_TRUE(
        c.Write("POST /api/set HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 100000\r\n\r\n" +
                std::string(1000, 'b')));
    auto r = c.Read();
    ASSERT_TRUE(r);
    EXPECT_EQ(r->result_int(), 413);
    EXPECT_TRUE(c.ClosedByServer());
  }
  {
    // Chunked: the limit holds on what arrives.
    HttpClient c(server->port());
    std::string chunked =
        "POST /api/set HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\n";
    for (int i = 0; i < 5; ++i) chunked += "3e8\r\n" + std::string(1000, 'c') + "\r\n";
    ASSERT_TRUE(c.Write(chunked + "0\r\n\r\n"));
    auto r = c.Read();
    ASSERT_TRUE(r);
    EXPECT_EQ(r->result_int(), 413);
  }
  {
    HttpClient c(server->port());
    auto r = c.Request("POST", "/api/set", "", std::string(4096, 'd'));  // at the limit: fine
    ASSERT_TRUE(r);
    EXPECT_EQ(r->body(), "4096");
  }
  for (const char* junk : {"GARBAGE\r\n\r\n", "GET /api/info HTTP/9.9\r\n\r\n",
                           "GET /api/info HTTP/1.1\r\nBad Header\r\n\r\n"}) {
    HttpClient c(server->port());
    ASSERT_TRUE(c.Write(junk));
    auto r = c.Read();
    ASSERT_TRUE(r) << junk;
    EXPECT_EQ(r->result_int(), 400) << junk;
    EXPECT_TRUE(c.ClosedByServer());
  }
  EXPECT_EQ(server->stats().bad_requests, 6u);
}

TEST(ConsoleLimits, SlowlorisIsCutOffWhileOthersAreServed) {
  ConsoleServerOptions o;
  o.request_timeout_s = 0.2;
  auto server = Serve(o);
  HttpClient slow(server->port());
  ASSERT_TRUE(slow.Write("GET /api/info HTTP/1.1\r\nHost: 127"));  // never finished
  HttpClient silent(server->port());                               // never sends at all
  for (int i = 0; i < 3; ++i) {
    HttpClient other(server->port());
    auto r = other.Request("GET", "/api/info");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->result_int(), 200);
  }
  auto r = slow.Read();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 408);
  EXPECT_TRUE(slow.ClosedByServer());
  EXPECT_TRUE(silent.ClosedByServer());
  EXPECT_GE(server->stats().timed_out, 2u);
  EXPECT_TRUE(WaitUntil([&] { return server->stats().connections == 0; }));
}

TEST(ConsoleLimits, IdleKeepAliveIsClosed) {
  ConsoleServerOptions o;
  o.idle_timeout_s = 0.2;
  auto server = Serve(o);
  HttpClient c(server->port());
  auto r = c.Request("GET", "/api/info");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 200);
  EXPECT_TRUE(c.ClosedByServer());
  EXPECT_GE(server->stats().timed_out, 1u);
}

TEST(ConsoleLimits, MaxConnections) {
  ConsoleServerOptions o;
  o.max_connections = 2;
  auto server = Serve(o);
  auto a = std::make_unique<HttpClient>(server->port());
  HttpClient b(server->port());
  ASSERT_TRUE(a->Request("GET", "/api/info"));
  ASSERT_TRUE(b.Request("GET", "/api/info"));
  EXPECT_EQ(server->stats().connections, 2u);
  {
    HttpClient third(server->port());
    auto r = third.Request("GET", "/api/info");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->result_int(), 503);
    EXPECT_TRUE(third.ClosedByServer());
  }
  EXPECT_EQ(server->stats().refused, 1u);
  a.reset();
  ASSERT_TRUE(WaitUntil([&] { return server->stats().connections == 1; }));
  HttpClient fourth(server->port());
  auto r = fourth.Request("GET", "/api/info");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 200);
}

TEST(ConsoleReplies, FromAnotherThreadTwiceNeverAndLate) {
  ConsoleServerOptions o;
  o.idle_timeout_s = 0.5;  // also the handlers' time to answer
  ConsoleServer server(o);
  std::mutex mu;
  std::vector<std::thread> threads;
  std::vector<Reply> kept;
  server.Route("GET", "/api/slow", Role::kRead, [&](const HttpRequest&, Reply reply) {
    std::lock_guard<std::mutex> lock(mu);
    threads.emplace_back([reply] {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      reply(JsonResponse(200, "\"late\""));
      reply(JsonResponse(500, "\"twice\""));  // ignored
    });
  });
  server.Route("GET", "/api/never", Role::kRead, [&](const HttpRequest&, Reply reply) {
    std::lock_guard<std::mutex> lock(mu);
    kept.push_back(std::move(reply));
  });
  ASSERT_TRUE(server.Start().ok());
  HttpClient c(server.port());
  for (int i = 0; i < 2; ++i) {  // keep-alive goes on after a late reply
    auto r = c.Request("GET", "/api/slow");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->result_int(), 200);
    EXPECT_EQ(r->body(), "\"late\"");
  }
  HttpClient n(server.port());
  auto r = n.Request("GET", "/api/never");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 503);
  EXPECT_TRUE(n.ClosedByServer());
  {
    std::lock_guard<std::mutex> lock(mu);
    ASSERT_EQ(kept.size(), 1u);
    kept[0](JsonResponse(200, "\"after the close\""));  // a no-op
  }
  {
    std::lock_guard<std::mutex> lock(mu);
    for (auto& t : threads) t.join();
  }
  const int port = server.port();
  server.Stop();
  HttpClient gone(port);
  EXPECT_FALSE(gone.connected() && gone.Request("GET", "/api/slow"));
  // A Reply kept past the server's life is dropped.
  Reply survivor;
  {
    ConsoleServer short_lived(o);
    short_lived.Route("GET", "/api/keep", Role::kRead, [&](const HttpRequest&, Reply reply) {
      std::lock_guard<std::mutex> lock(mu);
      survivor = std::move(reply);
    });
    ASSERT_TRUE(short_lived.Start().ok());
    HttpClient k(short_lived.port());
    ASSERT_TRUE(k.Write("GET /api/keep HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"));
    ASSERT_TRUE(WaitUntil([&] {
      std::lock_guard<std::mutex> lock(mu);
      return static_cast<bool>(survivor);
    }));
  }
  survivor(JsonResponse(200, "{}"));
}

}  // namespace
}  // namespace cvbar
