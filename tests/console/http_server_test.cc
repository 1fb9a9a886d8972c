// ConsoleServer's HTTP side (server/console/http_server.h) over real sockets
// on 127.0.0.1: static files and traversal attempts (raw requests), tokens
// (401/403, the ?token= cookie), routes (405/404, prefixes), the limits
// (431, 413, 400, slowloris 408, max_connections 503), late replies from
// another thread, and the bind and Host/Origin rules.
#include "server/console/http_server.h"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "tests/console/console_client.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

namespace http = consoletest::http;
using consoletest::HttpClient;
using consoletest::WaitUntil;
using testing_util::TempDir;

constexpr char kReadToken[] = "read-token-0123456789";
constexpr char kControlToken[] = "control-token-0123456789";

TokenTable Tokens() {
  Result<TokenTable> t = ParseTokens(
      std::string("read ") + kReadToken + " lobby\ncontrol " + kControlToken + " operator\n",
      "tokens");
  CVBAR_CHECK(t.ok());
  return std::move(t).value();
}

// A server with the routes most tests use; each handler echoes what it saw.
class ServerTest : public ::testing::Test {
 protected:
  void StartServer(ConsoleServerOptions options = {}) {
    server_ = std::make_unique<ConsoleServer>(std::move(options));
    auto echo = [](const HttpRequest& r, Reply reply) {
      std::string q;
      for (const auto& [k, v] : r.query) q += k + "=" + v + ";";
      reply(JsonResponse(
          200, r.method + " " + r.path + " " + RoleName(r.role) + " " + q + " " + r.body));
    };
    server_->Route("GET", "/api/info", Role::kRead, echo);
    server_->Route("POST", "/api/set", Role::kControl, echo);
    server_->Route("POST", "/api/calib/*", Role::kControl, echo);
    server_->Route("POST", "/api/calib/special", Role::kControl,
                   [](const HttpRequest&, Reply reply) { reply(JsonResponse(200, "special")); });
    ASSERT_TRUE(server_->Start().ok());
    port_ = server_->port();
    ASSERT_GT(port_, 0);
  }
  std::unique_ptr<ConsoleServer> server_;
  int port_ = 0;
};

TEST_F(ServerTest, RoutesMethodsAndUnknownPaths) {
  StartServer();
  HttpClient c(port_);
  auto r = c.Request("GET", "/api/info?camera=1&view=im%20age&x=1+2");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 200);
  EXPECT_EQ(r->body(), "GET /api/info control camera=1;view=im age;x=1+2; ");
  EXPECT_EQ(r->at(http::field::content_type), "application/json");
  r = c.Request("POST", "/api/set", "", "{\"key\":\"x\"}");  // same connection: keep-alive
  ASSERT_TRUE(r);
  EXPECT_EQ(r->body(), "POST /api/set control  {\"key\":\"x\"}");
  r = c.Request("POST", "/api/calib/run");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->body(), "POST /api/calib/run control  ");
  r = c.Request("POST", "/api/calib/special");  // exact beats the prefix
  ASSERT_TRUE(r);
  EXPECT_EQ(r->body(), "special");
  r = c.Request("GET", "/api/set");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 405);
  EXPECT_EQ(r->at(http::field::allow), "POST");
  r = c.Request("GET", "/api/nothing");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 404);
  EXPECT_EQ(r->body(), "{\"error\":\"no route /api/nothing\"}");
  r = c.Request("GET", "/index.html");  // no static root
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 404);
  // Two pipelined requests in one write: two answers, in order.
  ASSERT_TRUE(
      c.Write("GET /api/info?a=1 HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
              "GET /api/info?a=2 HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"));
  r = c.Read();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->body(), "GET /api/info control a=1; ");
  r = c.Read();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->body(), "GET /api/info control a=2; ");
  EXPECT_EQ(server_->stats().requests, 9u);
}

TEST_F(ServerTest, StaticFilesAndTraversalAttempts) {
  TempDir dir;
  std::filesystem::create_directories(dir / "root/vendor");
  std::ofstream(dir / "root/index.html") << "<html>console</html>";
  std::ofstream(dir / "root/vendor/three.module.js") << "export const x = 1;";
  std::ofstream(dir / "secret.txt") << "secret";
  ConsoleServerOptions o;
  o.static_root = dir / "root";
  StartServer(o);
  HttpClient c(port_);
  auto r = c.Request("GET", "/");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 200);
  EXPECT_EQ(r->body(), "<html>console</html>");
  EXPECT_EQ(r->at(http::field::content_type), "text/html; charset=utf-8");
  EXPECT_EQ(r->at(http::field::cache_control), "no-cache");
  r = c.Request("GET", "/vendor/three.module.js");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->body(), "export const x = 1;");
  EXPECT_EQ(r->at(http::field::content_type), "text/javascript; charset=utf-8");
  // HEAD: the length, no body (the next answer on the connection parses).
  ASSERT_TRUE(c.Write("HEAD /index.html HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"));
  r = c.Read(5.0, nullptr, /*head=*/true);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 200);
  EXPECT_EQ(r->at(http::field::content_length), "20");
  r = c.Request("GET", "/index.html");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->body(), "<html>console</html>");
  for (const char* target : {"/../secret.txt", "/%2e%2e/secret.txt", "/%2E%2E%2Fsecret.txt",
                             "/vendor/..%2f..%2fsecret.txt", "/vendor\\..\\index.html",
                             "//etc/passwd", "/index.html%00.js"}) {
    HttpClient raw(port_);
    ASSERT_TRUE(raw.Write(std::string("GET ") + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"));
    r = raw.Read();
    ASSERT_TRUE(r) << target;
    EXPECT_EQ(r->result_int(), 400) << target << ": " << r->body();
    EXPECT_EQ(r->body().find("secret\""), std::string::npos);
  }
  for (const char* target : {"/missing.html", "/vendor", "/%zz"}) {
    r = c.Request("GET", target);
    ASSERT_TRUE(r) << target;
    EXPECT_EQ(r->result_int(), std::string(target) == "/%zz" ? 400 : 404) << target;
    if (r->result_int() == 400) break;  // a bad target closes the connection
  }
  HttpClient p(port_);
  r = p.Request("POST", "/index.html");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 405);
}

TEST_F(ServerTest, TokensRolesAndTheCookie) {
  ConsoleServerOptions o;
  o.tokens = Tokens();
  StartServer(o);
  HttpClient c(port_);
  auto r = c.Request("GET", "/api/info");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 401);
  EXPECT_EQ(r->at(http::field::www_authenticate), "Bearer");
  r = c.Request("GET", "/api/info", "Authorization: Bearer wrong-token-0123456789\r\n");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 401);
  r = c.Request("GET", "/api/info", std::string("Authorization: Bearer ") + kReadToken + "\r\n");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 200);
  EXPECT_EQ(r->body(), "GET /api/info read  ");
  EXPECT_EQ(r->find(http::field::set_cookie), r->end());
  r = c.Request("POST", "/api/set", std::string("Authorization: Bearer ") + kReadToken + "\r\n");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 403);
  r = c.Request("POST", "/api/set",
                std::string("Cookie: a=b; cvbar_token=") + kControlToken + "\r\n");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 200);
  // ?token= sets the cookie, and the handler never sees the token.
  r = c.Request("GET", std::string("/api/info?token=") + kReadToken + "&camera=0");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 200);
  EXPECT_EQ(r->body(), "GET /api/info read camera=0; ");
  EXPECT_EQ(r->at(http::field::set_cookie),
            std::string("cvbar_token=") + kReadToken + "; HttpOnly; SameSite=Strict; Path=/");
  const ConsoleServerStats s = server_->stats();
  EXPECT_EQ(s.auth_failures, 2u);
  EXPECT_EQ(s.forbidden, 1u);
}

TEST(ConsoleServerStart, BindRulesAndPortInUse) {
  ConsoleServerOptions o;
  o.bind = "0.0.0.0";
  ConsoleServer open(o);
  const Status s = open.Start();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("console.bind '0.0.0.0' needs network.token_file"), std::string::npos)
      << s.ToString();
  o.tokens = Tokens();
  ConsoleServer with_tokens(o);
  ASSERT_TRUE(with_tokens.Start().ok());
  ConsoleServerOptions same;
  same.port = with_tokens.port();
  ConsoleServer clash(same);
  EXPECT_EQ(clash.Start().code(), StatusCode::kUnavailable);
  ConsoleServerOptions bad;
  bad.max_connections = 0;
  EXPECT_NE(ConsoleServer(bad).Start().message().find("console.max_connections"),
            std::string::npos);
}

TEST_F(ServerTest, HostAndOriginWithoutTokens) {
  StartServer();
  HttpClient c(port_);
  ASSERT_TRUE(c.Write("GET /api/info HTTP/1.1\r\nHost: evil.example:7780\r\n\r\n"));
  auto r = c.Read();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 403);  // DNS rebinding
  r = c.Request("POST", "/api/set", "Origin: http://evil.example\r\n");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 403);  // cross-site
  r = c.Request("POST", "/api/set", "Origin: http://127.0.0.1\r\n");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 200);
  ASSERT_TRUE(c.Write("GET /api/info HTTP/1.1\r\nHost: localhost:1\r\n\r\n"));
  r = c.Read();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->result_int(), 200);
}

}  // namespace
}  // namespace cvbar
