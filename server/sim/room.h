// The procedural room the synthetic cameras stand in: the static background
// of every synthetic image.
//
// A box around the rig (world frame, metres: x in [-2.2, 2.2], floor at
// y = -1.3, ceiling at y = 1.4, z from -0.3 to the back wall at 3.6): a back
// wall with a door, a framed picture, a light switch, a skirting board and a
// shelf of books; plaster side walls and ceiling; a tiled floor; all lit by a
// ceiling lamp above the viewer (surfaces darken away from it). Textures are
// value noise over seeded hashes (server/sim/hash.h), so a room is a pure
// function of (camera, options): the same bytes in every process.
//
// Each pixel is the mean of 2x2 rays through the ideal camera (distortion is
// ignored), rounded to 8 bits. A 640x480 room costs ~50 ms, hence the
// process-wide cache: tests and sources build many rigs of the same geometry.
//
//   cv::Mat room = CachedRoom(rig.cameras[0], RoomOptions{});   // never write it
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>

#include "server/vision/camera.h"

namespace cvbar {

struct RoomOptions {
  bool textured = true;         // false: flat_bgr everywhere
  cv::Vec3b flat_bgr{0, 0, 0};  // the colour of an untextured room
  uint64_t seed = 2006;         // the texture
};

// The room as `camera` sees it: a new CV_8UC3 BGR image of the camera's size.
cv::Mat RenderRoom(const CameraModel& camera, const RoomOptions& options);

// RenderRoom through a process-wide cache keyed by the camera's size,
// intrinsics and pose and the options (thread-safe; at most 16 rooms are kept,
// the cache is emptied when full). The image is shared between callers: read
// it, never write it.
cv::Mat CachedRoom(const CameraModel& camera, const RoomOptions& options);

}  // namespace cvbar
