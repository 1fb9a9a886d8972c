// ExpectSameFrame: a PoseFrame that went through the wire (convert, the
// server, the client) is the one that was sent: every field of the frame and
// of each object, the rotation to rounding (renormalising a unit quaternion).
// t_receive_ns is not compared: the receiving side stamps it.
#pragma once

#include <gtest/gtest.h>

#include "server/base/pose.h"

namespace cvbar::nettest {

inline void ExpectSameFrame(const PoseFrame& want, const PoseFrame& got) {
  EXPECT_EQ(got.seq, want.seq);
  EXPECT_EQ(got.t_capture_ns, want.t_capture_ns);
  EXPECT_EQ(got.t_publish_ns, want.t_publish_ns);
  ASSERT_EQ(got.objects.size(), want.objects.size());
  for (size_t i = 0; i < want.objects.size(); ++i) {
    const ObjectPose& a = want.objects[i];
    const ObjectPose& b = got.objects[i];
    EXPECT_EQ(b.name, a.name);
    EXPECT_EQ(b.world_from_object.translation, a.world_from_object.translation);
    EXPECT_LT(
        (b.world_from_object.rotation.coeffs() - a.world_from_object.rotation.coeffs()).norm(),
        1e-15);
    EXPECT_EQ(b.velocity_in_world, a.velocity_in_world);
    EXPECT_EQ(b.raw_world_from_object.translation, a.raw_world_from_object.translation);
    EXPECT_EQ(b.tracked, a.tracked);
    EXPECT_EQ(b.stale_age_s, a.stale_age_s);
    EXPECT_EQ(b.dof, a.dof);
  }
}

}  // namespace cvbar::nettest
