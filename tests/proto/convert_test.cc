#include "proto/convert.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <map>
#include <random>
#include <string>

#include "tests/proto/expect_same_frame.h"

namespace cvbar {
namespace {

std::mt19937 Rng() { return std::mt19937(static_cast<unsigned>(std::rand())); }

Eigen::Vector3d RandomVec(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-3, 3);
  return Eigen::Vector3d(u(rng), u(rng), u(rng));
}

Eigen::Quaterniond RandomQuat(std::mt19937& rng) {
  std::normal_distribution<double> n;
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized();
}

TEST(Convert, PoseFrameRoundTripsBitExactly) {
  std::mt19937 rng = Rng();
  PoseFrame f;
  f.seq = 77;
  f.t_capture_ns = 1'000'000'123;
  f.t_receive_ns = 1'003'500'123;
  f.t_publish_ns = 1'004'000'456;
  for (int i = 0; i < 8; ++i) {
    ObjectPose p;
    p.name = "obj" + std::to_string(i);
    p.world_from_object.translation = RandomVec(rng);
    p.world_from_object.rotation = RandomQuat(rng);
    p.velocity_in_world = RandomVec(rng);
    p.raw_world_from_object.translation = RandomVec(rng);
    p.tracked = i % 2 == 0;
    p.stale_age_s = p.tracked ? 0.0 : 0.125 * i;
    p.dof = i % 3 == 0 ? 6 : 3;
    f.objects.push_back(p);
  }
  v1::PoseFrame wire;
  ToProto(f, &wire);
  // Through bytes, as on the network.
  v1::PoseFrame parsed;
  ASSERT_TRUE(parsed.ParseFromString(wire.SerializeAsString()));
  const PoseFrame g = FromProto(parsed);
  EXPECT_EQ(g.t_receive_ns, f.t_receive_ns);
  nettest::ExpectSameFrame(f, g);
  EXPECT_NE(g.Find("obj3"), nullptr);
}

TEST(Convert, QuaternionsFromTheWireAreUnit) {
  v1::Quat q;
  q.set_w(2);
  q.set_z(2);
  Eigen::Quaterniond r = FromProto(q);
  EXPECT_NEAR(r.norm(), 1.0, 1e-15);
  EXPECT_NEAR(r.w(), std::sqrt(0.5), 1e-15);
  EXPECT_NEAR(r.z(), std::sqrt(0.5), 1e-15);
  EXPECT_TRUE(FromProto(v1::Quat()).isApprox(Eigen::Quaterniond::Identity()));  // absent
  q.set_w(std::nan(""));
  EXPECT_TRUE(FromProto(q).isApprox(Eigen::Quaterniond::Identity()));
  v1::ObjectPose p;  // no orientation at all
  EXPECT_TRUE(FromProto(p).world_from_object.rotation.isApprox(Eigen::Quaterniond::Identity()));
}

TEST(Convert, EveryStatusCodeMapsOneToOne) {
  for (int c = 1; c <= 16; ++c) {
    const Status s(static_cast<StatusCode>(c), "why " + std::to_string(c));
    v1::Error e;
    ToProto(s, &e);
    EXPECT_EQ(static_cast<int>(e.code()), c);
    EXPECT_EQ(v1::ErrorCode_Name(e.code()), std::string("ERROR_CODE_") + StatusCodeName(s.code()));
    const Status back = FromProto(e);
    EXPECT_EQ(back.code(), s.code());
    EXPECT_EQ(back.message(), s.message());
  }
}

TEST(Convert, ErrorFromTheWireIsNeverOk) {
  v1::Error e;  // code OK, no message
  Status s = FromProto(e);
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kUnknown);
  e.set_code(static_cast<v1::ErrorCode>(99));  // from a newer peer
  e.set_message("new code");
  s = FromProto(e);
  EXPECT_EQ(s.code(), StatusCode::kUnknown);
  EXPECT_EQ(s.message(), "new code");
}

TEST(Convert, ServiceTypesRoundTrip) {
  std::mt19937 rng = Rng();
  ServerInfo info{.protocol_version = 1,
                  .server_name = "trackd",
                  .capabilities = {"pose-stream", "teach"},
                  .canvas_width_m = 2.4,
                  .canvas_height_m = 1.8};
  v1::Hello hello;
  ToProto(info, &hello);
  ServerInfo info2 = FromProto(hello);
  EXPECT_EQ(info2.server_name, info.server_name);
  EXPECT_EQ(info2.capabilities, info.capabilities);
  EXPECT_EQ(info2.canvas_width_m, 2.4);
  EXPECT_EQ(info2.canvas_height_m, 1.8);
  EXPECT_EQ(info2.protocol_version, 1u);

  std::vector<ObjectInfo> objects = {{"head", "head", 6}, {"wand", "point", 3}};
  v1::ObjectList list;
  ToProto(objects, &list);
  std::vector<ObjectInfo> objects2 = FromProto(list);
  ASSERT_EQ(objects2.size(), 2u);
  EXPECT_EQ(objects2[1].name, "wand");
  EXPECT_EQ(objects2[1].kind, "point");
  EXPECT_EQ(objects2[0].dof, 6);

  Stats stats;
  stats.values = {{"tracker.rate_hz", 60.0}, {"tracker.latency_ms", 4.25}};
  v1::Stats ws;
  ToProto(stats, &ws);
  EXPECT_EQ(FromProto(ws).values, stats.values);

  WorldSnapshot world;
  world.version = 9;
  WorldNode n;
  n.name = "skull";
  n.kind = "virtual";
  n.parent = "head_node";
  n.mesh = "ch2";
  n.material = "bone";
  n.parent_from_node = Rigid3d(RandomQuat(rng), RandomVec(rng));
  n.world_from_node = Rigid3d(RandomQuat(rng), RandomVec(rng));
  world.nodes.push_back(n);
  n.name = "head_node";
  n.kind = "real";
  n.tracked_object = "head";
  world.nodes.push_back(n);
  v1::WorldSnapshot ww;
  ToProto(world, &ww);
  WorldSnapshot world2 = FromProto(ww);
  EXPECT_EQ(world2.version, 9u);
  ASSERT_EQ(world2.nodes.size(), 2u);
  EXPECT_EQ(world2.nodes[0].material, "bone");
  EXPECT_EQ(world2.nodes[1].tracked_object, "head");
  EXPECT_EQ(world2.nodes[0].parent_from_node.translation, n.parent_from_node.translation);
  EXPECT_TRUE(world2.nodes[0].world_from_node.rotation.isApprox(n.world_from_node.rotation, 1e-15));
  EXPECT_EQ(world2.nodes[0].world_from_node.translation, n.world_from_node.translation);

  TeachRequest req{.camera = 1, .x = 5, .y = 6, .width = 7, .height = 8, .marker = "red"};
  v1::Query::Teach wt;
  ToProto(req, &wt);
  TeachRequest req2 = FromProto(wt);
  EXPECT_EQ(req2.camera, 1);
  EXPECT_EQ(req2.x, 5);
  EXPECT_EQ(req2.y, 6);
  EXPECT_EQ(req2.width, 7);
  EXPECT_EQ(req2.height, 8);
  EXPECT_EQ(req2.marker, "red");

  TeachResult res{.marker = "red", .hue_min = 170, .hue_max = 8, .sat_min = 90, .val_min = 60};
  v1::TeachResult wr;
  ToProto(res, &wr);
  TeachResult res2 = FromProto(wr);
  EXPECT_EQ(res2.marker, "red");
  EXPECT_EQ(res2.hue_min, 170);
  EXPECT_EQ(res2.hue_max, 8);
  EXPECT_EQ(res2.sat_min, 90);
  EXPECT_EQ(res2.val_min, 60);
}

// Swap barrier request and result (frame lock): every field, at its extremes.
TEST(Convert, SwapBarrierRoundTrips) {
  const SwapBarrierRequest req{
      .group = "cave", .frame = ~uint64_t{0}, .members = 4, .deadline_ns = -7};
  v1::Query::SwapBarrier wq;
  ToProto(req, &wq);
  const SwapBarrierRequest req2 = FromProto(wq);
  EXPECT_EQ(req2.group, "cave");
  EXPECT_EQ(req2.frame, ~uint64_t{0});
  EXPECT_EQ(req2.members, 4u);
  EXPECT_EQ(req2.deadline_ns, -7);

  const SwapBarrierResult res{
      .frame = 12, .arrived = 3, .complete = true, .release_ns = 9'000'000'001};
  v1::SwapBarrierResult wr;
  ToProto(res, &wr);
  const SwapBarrierResult res2 = FromProto(wr);
  EXPECT_EQ(res2.frame, 12u);
  EXPECT_EQ(res2.arrived, 3u);
  EXPECT_TRUE(res2.complete);
  EXPECT_EQ(res2.release_ns, 9'000'000'001);
}

// The wire's stats names are a contract (cvbar-pose stats, scripts): every
// DaemonStats field lands under the name documented beside it.
TEST(Convert, FlattenStatsUsesTheDocumentedNames) {
  DaemonStats s;
  s.frames = 1;
  s.rate_hz = 2;
  s.latency_ms = 3;
  s.reprojection_rms_px = 4;
  s.blobs = 5;
  s.points = 6;
  s.source_errors = 7;
  s.pipeline = {8, 9, 10, 11, 12, 13, 14};
  s.cameras.resize(2);
  s.cameras[1] = {15, 16, 17, 18, 19, true};
  s.objects = {{"head", true, 0.0}, {"wand", false, 20}};
  s.server = {21, 22, 23, 24};
  s.server.frames_rate_limited = 25;
  s.server.udp_datagrams = 26;
  s.server.auth_failures = 27;
  s.server.permission_denied = 28;
  s.server.publish_dropped = 29;
  s.server.world_dropped = 30;
  s.server.udp_handshakes = 31;
  s.server.udp_handshakes_refused = 32;
  s.server.udp_stopped_unreachable = 33;
  s.server.udp_stopped_lease = 34;
  s.server.udp_stopped_stalled = 35;
  const std::map<std::string, double> want = {
      {"tracker.frames", 1},
      {"tracker.rate_hz", 2},
      {"tracker.latency_ms", 3},
      {"tracker.reprojection_rms_px", 4},
      {"tracker.blobs", 5},
      {"tracker.points", 6},
      {"source.errors", 7},
      {"pipeline.motion_ms", 8},
      {"pipeline.colour_ms", 9},
      {"pipeline.blob_ms", 10},
      {"pipeline.correspondence_ms", 11},
      {"pipeline.triangulation_ms", 12},
      {"pipeline.objects_ms", 13},
      {"pipeline.total_ms", 14},
      {"camera.0.fps", 0},
      {"camera.0.frames", 0},
      {"camera.0.dropped", 0},
      {"camera.0.missing", 0},
      {"camera.0.bad_size", 0},
      {"camera.0.connected", 0},
      {"camera.1.fps", 15},
      {"camera.1.frames", 16},
      {"camera.1.dropped", 17},
      {"camera.1.missing", 18},
      {"camera.1.bad_size", 19},
      {"camera.1.connected", 1},
      {"object.head.tracked", 1},
      {"object.head.stale_age_s", 0},
      {"object.wand.tracked", 0},
      {"object.wand.stale_age_s", 20},
      {"server.clients", 21},
      {"server.frames_dropped", 22},
      {"server.sessions_timed_out", 23},
      {"server.sessions_rejected", 24},
      {"server.frames_rate_limited", 25},
      {"server.udp_datagrams", 26},
      {"server.auth_failures", 27},
      {"server.permission_denied", 28},
      {"server.publish_dropped", 29},
      {"server.world_dropped", 30},
      {"server.udp_handshakes", 31},
      {"server.udp_handshakes_refused", 32},
      {"server.udp_stopped_unreachable", 33},
      {"server.udp_stopped_lease", 34},
      {"server.udp_stopped_stalled", 35},
  };
  EXPECT_EQ(FlattenStats(s), want);
}

TEST(Convert, AccessAndParametersRoundTrip) {
  ServerInfo info;
  info.auth_required = true;
  v1::Hello hello;
  ToProto(info, &hello);
  EXPECT_TRUE(hello.auth_required());
  EXPECT_TRUE(FromProto(hello).auth_required);
  const std::vector<Parameter> params = {{"pipeline.motion.delta1", "10", "grey levels"},
                                         {"objects.head.filter.kind", "kalman", ""}};
  v1::ParameterList list;
  ToProto(params, &list);
  const std::vector<Parameter> back = FromProto(list);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].key, "pipeline.motion.delta1");
  EXPECT_EQ(back[0].value, "10");
  EXPECT_EQ(back[0].help, "grey levels");
  EXPECT_EQ(back[1].value, "kalman");
}

}  // namespace
}  // namespace cvbar
