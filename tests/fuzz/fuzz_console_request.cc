// fuzz_console_request: the operator console's HTTP and WebSocket server on
// hostile browser bytes, and its JSON reader.
//
// One real ConsoleServer (loopback, port chosen by the OS, a token table,
// static pages in a temporary folder, a read route, a control route that
// parses its JSON body and a WebSocket handler that parses watch messages)
// runs for the whole process. Each input is, at once:
//   - a client's byte stream: a fresh TCP connection writes it, half-closes
//     and reads whatever the server answers until it closes or 50 ms pass;
//     checked: the answer, when one comes, starts with an HTTP/1.x status
//     line, and never holds a file from outside the static root;
//   - a JSON document for ParseJson: an error names its byte, a value that
//     parses is nested no deeper than the bound.
// Every 64 inputs a well-behaved client still gets /api/info with the read
// token, and the server's connections fall back to what is open.
#include <cerrno>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <thread>

#include "server/base/log.h"
#include "server/console/http_server.h"
#include "server/console/json_reader.h"
#include "tests/fuzz/fuzz_util.h"

namespace cvbar::fuzz {
namespace {

constexpr uint64_t kHealthEvery = 64;
constexpr char kReadToken[] = "read-token-0123456789";

class Watch final : public WsHandler {
 public:
  void OnOpen(uint64_t, Role) override {}
  void OnMessage(uint64_t, const std::string& text) override { (void)ParseJson(text); }
  void OnClose(uint64_t) override {}
};

struct Console {
  std::string root;
  Watch watch;
  std::unique_ptr<ConsoleServer> server;
  uint64_t inputs = 0;
};

// Never destroyed: libFuzzer ends the process with exit().
Console& TheConsole() {
  static Console* c = [] {
    auto* c = new Console;
    c->root = (std::filesystem::temp_directory_path() / "cvbar_fuzz_console").string();
    std::filesystem::create_directories(c->root + "/js");
    std::ofstream(c->root + "/index.html") << "<html>cvbar</html>\n";
    std::ofstream(c->root + "/js/a.js") << "export {};\n";
    // A secret beside the root: no request may ever show it.
    std::ofstream(c->root + "/../cvbar_fuzz_secret.txt") << "SECRET-OUTSIDE-THE-ROOT\n";
    ConsoleServerOptions o;
    o.port = 0;
    o.static_root = c->root;
    o.request_timeout_s = 0.2;
    o.idle_timeout_s = 0.2;
    Result<TokenTable> tokens = ParseTokens(
        std::string("read ") + kReadToken + "\ncontrol control-token-0123456789\n", "fuzz tokens");
    FUZZ_ASSERT(tokens.ok(), "tokens: %s", tokens.status().ToString().c_str());
    o.tokens = *tokens;
    c->server = std::make_unique<ConsoleServer>(o);
    c->server->Route("GET", "/api/info", Role::kRead, [](const HttpRequest&, Reply reply) {
      reply(JsonResponse(200, "{\"name\":\"fuzz\"}"));
    });
    c->server->Route("POST", "/api/teach", Role::kControl, [](const HttpRequest& r, Reply reply) {
      Result<JsonValue> body = ParseJson(r.body);
      reply(body.ok() ? JsonResponse(200, "{}") : JsonError(400, body.status().message()));
    });
    c->server->SetWsHandler(&c->watch);
    SetLogSpec("error");  // refusals are logged once a minute; keep the run quiet
    const Status s = c->server->Start();
    FUZZ_ASSERT(s.ok(), "ConsoleServer::Start: %s", s.ToString().c_str());
    return c;
  }();
  return *c;
}

// `sent`: the input. The server may echo what it was sent (a bad method in
// its 400), and libFuzzer learns the secret's text from this very check, so
// only an answer holding the secret that the input did not hold counts.
void CheckAnswer(std::string_view sent, const std::string& bytes) {
  if (bytes.empty()) return;  // closed or timed out before answering
  FUZZ_ASSERT(bytes.rfind("HTTP/1.1 ", 0) == 0 || bytes.rfind("HTTP/1.0 ", 0) == 0,
              "the server answered '%.40s'", bytes.c_str());
  constexpr std::string_view kSecret = "SECRET-OUTSIDE-THE-ROOT";
  FUZZ_ASSERT(
      sent.find(kSecret) != std::string_view::npos || bytes.find(kSecret) == std::string::npos,
      "a file outside the static root was served");
}

void CheckJson(const uint8_t* data, size_t size) {
  Result<JsonValue> v = ParseJson(std::string_view(reinterpret_cast<const char*>(data), size));
  if (!v.ok()) {
    FUZZ_ASSERT(v.status().message().rfind("json: ", 0) == 0, "error without its prefix: %s",
                v.status().message().c_str());
    return;
  }
  // Whatever parsed is well formed: a depth within the bound.
  int depth = 0;
  for (const JsonValue* x = &*v; x && (x->is_array() || x->is_object()); ++depth) {
    FUZZ_ASSERT(depth <= kMaxJsonDepth, "nested %d deep", depth);
    x = x->is_array() ? (x->items().empty() ? nullptr : &x->items()[0]) : nullptr;
  }
}

void CheckStillServes(Console& c) {
  const std::string req = std::string("GET /api/info HTTP/1.1\r\nHost: 127.0.0.1\r\n") +
                          "Authorization: Bearer " + kReadToken + "\r\nConnection: close\r\n\r\n";
  const std::string answer =
      ExchangeBytes(c.server->port(), reinterpret_cast<const uint8_t*>(req.data()), req.size(),
                    std::chrono::milliseconds(3000));
  FUZZ_ASSERT(answer.rfind("HTTP/1.1 200", 0) == 0, "a good request got '%.60s'", answer.c_str());
  // Every fuzz connection has been closed by the client; the server's
  // sockets follow within its timeouts.
  for (int i = 0; i < 300 && c.server->stats().connections > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  FUZZ_ASSERT(c.server->stats().connections == 0, "%llu connections still open",
              static_cast<unsigned long long>(c.server->stats().connections));
}

}  // namespace
}  // namespace cvbar::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cvbar::fuzz;
  Console& c = TheConsole();
  CheckJson(data, size);
  CheckAnswer(std::string_view(reinterpret_cast<const char*>(data), size),
              ExchangeBytes(c.server->port(), data, size));
  if (++c.inputs % kHealthEvery == 0) CheckStillServes(c);
  return 0;
}
