#include "server/base/pose_json.h"

#include <gtest/gtest.h>

namespace cvbar {
namespace {

TEST(PoseJson, FrameHasEveryField) {
  PoseFrame f;
  f.seq = 42;
  f.t_capture_ns = 123456789;
  f.t_receive_ns = 123500000;
  f.t_publish_ns = 123999999;
  ObjectPose p;
  p.name = "he\"ad";
  p.tracked = false;
  p.stale_age_s = 0.25;
  p.world_from_object.translation = {0.1, -0.2, 1.5};
  f.objects.push_back(p);
  const std::string j = PoseFrameJson(f);
  EXPECT_EQ(j.rfind("{\"seq\":42,\"t_capture_ns\":123456789,\"t_receive_ns\":123500000,"
                    "\"t_publish_ns\":123999999,",
                    0),
            0u)
      << j;
  EXPECT_NE(j.find("\"name\":\"he\\\"ad\""), std::string::npos) << j;
  EXPECT_NE(j.find("\"tracked\":false,\"stale_age_s\":0.250000,\"dof\":3"), std::string::npos) << j;
  EXPECT_NE(j.find("\"position\":[0.100000,-0.200000,1.500000]"), std::string::npos) << j;
  EXPECT_NE(j.find("\"orientation\":[1.000000,0.000000"), std::string::npos) << j;
  EXPECT_EQ(PoseFrameJson(f, false).find("t_publish_ns"), std::string::npos);
  EXPECT_EQ(PoseFrameJson(f, false).find("t_receive_ns"), std::string::npos);
}

}  // namespace
}  // namespace cvbar
