// fuzz_request_handler: the daemon's session code on hostile client bytes.
//
// One real PoseServer (loopback, port chosen by the OS) over the
// deterministic FakePoseService runs for the whole process. Each input is a
// client's byte stream: a fresh TCP connection writes it, half-closes and
// reads whatever the server answers until the server closes or 50 ms pass
// (so framing errors, Subscribe, every Query kind -- unknown ones too -- and
// the service's failures all run through the real session). Checked:
//   - the server's bytes are valid frames: Hello first, and an Error, when
//     one comes, is the last message (the session closes after it);
//   - every 64 inputs a well-behaved PoseClient still connects and gets the
//     head's pose, and the server's session count falls back to zero (no
//     session outlives its connection).
#include <fcntl.h>
#include <poll.h>
#include <signal.h>

#include <cerrno>
#include <chrono>
#include <cstddef>
#include <cstdint>

#include "client/pose/pose_client.h"
#include "proto/framing.h"
#include "server/base/log.h"
#include "server/net/pose_server.h"
#include "tests/fuzz/fuzz_util.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar::fuzz {
namespace {

constexpr uint64_t kHealthEvery = 64;

struct Daemon {
  nettest::FakePoseService service;
  PoseServer server{&service, [] {
                      PoseServer::Options o;
                      o.port = 0;
                      o.linger_ms = 100;
                      o.hello_timeout_ms = 1000;
                      o.max_frame_bytes = 64 * 1024;
                      return o;
                    }()};
  uint64_t inputs = 0;
};

// Never destroyed: libFuzzer ends the process with exit(), and a server
// stopping under the atexit handlers would only add noise.
Daemon& TheDaemon() {
  static Daemon* d = [] {
    auto* d = new Daemon;
    d->service.slow_ms = 1;  // GetPose("slow") sleeps on the io thread
    const Status s = d->server.Start();
    FUZZ_ASSERT(s.ok(), "PoseServer::Start: %s", s.ToString().c_str());
    return d;
  }();
  return *d;
}

// Checks the server's answer as far as it arrived (it may be cut short).
void CheckServerBytes(const std::string& bytes) {
  FrameDecoder dec(FrameDecoder::Options{size_t{1} << 20});
  dec.Feed(bytes);
  v1::Message m;
  int index = 0;
  bool saw_error = false;
  for (;; ++index) {
    Result<bool> got = dec.Next(&m);
    FUZZ_ASSERT(got.ok(), "the server sent a broken frame: %s", got.status().ToString().c_str());
    if (!*got) break;
    FUZZ_ASSERT(!saw_error, "the server sent message %d after its Error", index);
    if (index == 0)
      FUZZ_ASSERT(m.body_case() == v1::Message::kHello, "first message is body %d, not Hello",
                  static_cast<int>(m.body_case()));
    if (m.body_case() == v1::Message::kError) {
      saw_error = true;
      FUZZ_ASSERT(m.error().code() != v1::ERROR_CODE_OK && !m.error().message().empty(),
                  "the server's Error has no code or message");
    }
    if (m.body_case() == v1::Message::kReply && m.reply().result_case() == v1::Reply::kError)
      FUZZ_ASSERT(!m.reply().error().message().empty(), "an error Reply without a message");
  }
}

void CheckStillServes(Daemon& d) {
  PoseClient::Options o;
  o.port = d.server.port();
  o.client_name = "fuzz-health";
  PoseClient client(o);
  Status s = client.Connect();
  FUZZ_ASSERT(s.ok(), "a well-behaved client cannot connect: %s", s.ToString().c_str());
  Result<ObjectPose> head = client.GetPose("head");
  FUZZ_ASSERT(head.ok() && head->name == "head", "GetPose(head) failed: %s",
              head.status().ToString().c_str());
  client.Close();
  FUZZ_ASSERT(nettest::WaitUntil([&] { return d.server.client_count() == 0; }, 3000),
              "%zu sessions still open after their clients left", d.server.client_count());
}

}  // namespace
}  // namespace cvbar::fuzz

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  ::signal(SIGPIPE, SIG_IGN);
  cvbar::SetLogSpec("error");
  cvbar::fuzz::TheDaemon();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cvbar::fuzz;
  Daemon& d = TheDaemon();
  CheckServerBytes(ExchangeBytes(d.server.port(), data, size));
  if (++d.inputs % kHealthEvery == 0) CheckStillServes(d);
  return 0;
}
