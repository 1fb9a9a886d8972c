// cvbar-console-load: N WebSocket clients that watch every camera of a
// console, like N browsers on the Cameras page, for the throughput figures
// of scripts/bench (a test tool in build/bin; nothing installs it).
//
//   cvbar-console-load PORT CLIENTS SECONDS [TOKEN] [VIEW]
// prints "clients N: images I (I/s per client), bytes B, states S".
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "tests/console/console_client.h"

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: cvbar-console-load PORT CLIENTS SECONDS [TOKEN] [VIEW]\n");
    return 2;
  }
  const int port = std::atoi(argv[1]);
  const int clients = std::atoi(argv[2]);
  const double seconds = std::atof(argv[3]);
  std::vector<std::pair<std::string, std::string>> auth;
  if (argc > 4 && argv[4][0]) auth.push_back({"Authorization", std::string("Bearer ") + argv[4]});
  const std::string view = argc > 5 ? argv[5] : "image";
  std::atomic<uint64_t> images{0}, bytes{0}, states{0};
  std::atomic<bool> failed{false};
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&] {
      cvbar::consoletest::WsClient ws;
      if (ws.Connect(port, "/ws", auth)) {
        std::fprintf(stderr, "cvbar-console-load: cannot connect to port %d\n", port);
        failed = true;
        return;
      }
      ws.WriteText(R"({"type":"watch","views":[{"camera":0,"view":")" + view +
                   R"(","blobs":true},{"camera":1,"view":")" + view + R"(","blobs":true}]})");
      while (std::chrono::steady_clock::now() < until) {
        std::optional<cvbar::consoletest::WsClient::Message> m = ws.Read(5.0);
        if (!m) {
          std::fprintf(stderr, "cvbar-console-load: the console stopped sending\n");
          failed = true;
          return;
        }
        (m->binary ? images : states) += 1;
        bytes += m->data.size();
      }
      ws.Close();
    });
  }
  for (std::thread& t : threads) t.join();
  std::printf("clients %d: images %llu (%.1f/s per client), bytes %llu, states %llu\n", clients,
              static_cast<unsigned long long>(images.load()),
              clients ? images.load() / seconds / clients : 0.0,
              static_cast<unsigned long long>(bytes.load()),
              static_cast<unsigned long long>(states.load()));
  return failed ? 1 : 0;
}
