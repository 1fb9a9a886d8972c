// Wire-protocol throughput: encode / decode of a PoseFrame with 8 objects
// (plain struct <-> proto <-> framed bytes, as the server and client do it),
// and loopback fan-out: publish one frame and wait until N subscribed
// PoseClients have it.
#include <benchmark/benchmark.h>

#include <memory>
#include <vector>

#include "client/pose/pose_client.h"
#include "proto/convert.h"
#include "proto/framing.h"
#include "server/base/log.h"
#include "server/net/pose_server.h"
#include "tests/proto/fake_pose_service.h"

namespace cvbar {
namespace {

void BM_EncodePoseFrame8(benchmark::State& state) {
  const PoseFrame frame = nettest::MakeFrame(1, 8);
  v1::Message m;
  std::string out;
  for (auto _ : state) {
    out.clear();
    ToProto(frame, m.mutable_pose_frame());
    benchmark::DoNotOptimize(AppendFrame(m, &out).ok());
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["frame_bytes"] = static_cast<double>(out.size());
}
BENCHMARK(BM_EncodePoseFrame8);

void BM_DecodePoseFrame8(benchmark::State& state) {
  v1::Message m;
  ToProto(nettest::MakeFrame(1, 8), m.mutable_pose_frame());
  const std::string bytes = *EncodeFrame(m);
  FrameDecoder dec;
  v1::Message got;
  for (auto _ : state) {
    dec.Feed(bytes);
    benchmark::DoNotOptimize(dec.Next(&got).ok());
    PoseFrame f = FromProto(got.pose_frame());
    benchmark::DoNotOptimize(f.objects.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_DecodePoseFrame8);

void BM_EncodeDecodePoseFrame8(benchmark::State& state) {
  const PoseFrame frame = nettest::MakeFrame(1, 8);
  v1::Message m, got;
  std::string out;
  FrameDecoder dec;
  for (auto _ : state) {
    out.clear();
    ToProto(frame, m.mutable_pose_frame());
    (void)AppendFrame(m, &out);
    dec.Feed(out);
    (void)dec.Next(&got);
    PoseFrame f = FromProto(got.pose_frame());
    benchmark::DoNotOptimize(f.objects.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_EncodeDecodePoseFrame8);

// One iteration: Publish() one 8-object frame, then every client's
// NextFrame() until it returns that frame. Items = frames delivered to all.
void BM_LoopbackFanOut(benchmark::State& state) {
  SetLogSpec("warn");
  const int n = static_cast<int>(state.range(0));
  nettest::FakePoseService service;
  PoseServer server(&service, {.port = 0, .max_queued_frames = 64});
  if (!server.Start().ok()) {
    state.SkipWithError("cannot start the server");
    return;
  }
  std::vector<std::unique_ptr<PoseClient>> clients;
  for (int i = 0; i < n; ++i) {
    auto c = std::make_unique<PoseClient>(
        PoseClient::Options{.host = "127.0.0.1", .port = server.port()});
    if (!c->Connect().ok() || !c->Subscribe().ok() || !c->ListObjects().ok()) {
      state.SkipWithError("cannot connect a client");
      return;
    }
    clients.push_back(std::move(c));
  }
  uint64_t seq = 0;
  for (auto _ : state) {
    server.Publish(nettest::MakeFrame(++seq, 8));
    for (auto& c : clients) {
      for (;;) {
        Result<PoseFrame> f = c->NextFrame(2000);
        if (!f.ok()) {
          state.SkipWithError(f.status().ToString().c_str());
          return;
        }
        if (f->seq == seq) break;
      }
    }
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["client_frames/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * n, benchmark::Counter::kIsRate);
  state.counters["dropped"] = static_cast<double>(server.frames_dropped());
}
BENCHMARK(BM_LoopbackFanOut)->Arg(1)->Arg(4)->Arg(16)->UseRealTime();

}  // namespace
}  // namespace cvbar

BENCHMARK_MAIN();
