// Motion filter: finds the moving areas of one camera's image stream.
//
// The algorithm is the seed's three-image background estimation, run on every
// `subsample`-th pixel in x and y:
//   BCDiff = |current - background|,  LCDiff = |current - last|,
// where |.| is the largest absolute difference over B, G and R (colour, the
// default) or the difference of a cheap luma (B + 2G + R) / 4. Luma alone is
// blind to a saturated marker whose luma matches the background (an orange
// or green ball on a mid-grey wall); the colour difference costs ~1.5x.
// Grey input uses its one channel.
//   A pixel is "still" in a frame when LCDiff < delta1. Each pixel keeps a
//   history of its last history_x still bits and their count; when at least
//   still_y of the last history_x frames were still, the pixel is background
//   again (background := current).
//   A pixel is moving when BCDiff > delta2 (against the background before
//   this frame's update).
// Homogeneous objects change little inside, so the test above mostly finds
// their contours. The run fill closes them: along each row, the pixels after a
// moving pixel are collected until the next moving pixel, then marked moving;
// a run that reaches the margin (the end of the row, or a gap longer than
// max_run_px) is dropped.
// Moving pixels are grouped into 8-connected components (run-based labelling);
// each component's bounding box, in full-resolution pixels, padded by
// region_pad_px and merged with the boxes it touches, is a moving region.
//
// The first frame (and the first after Reset, or after the image type
// changed) becomes the background and reports no motion. An object that stops
// moving is absorbed into the background after still_y frames; callers that
// must keep tracking it search around its last known position (CameraFrontEnd
// does).
//
// Cost: O(width * height / subsample^2), SIMD over contiguous rows (OpenCV
// universal intrinsics), no allocation per frame once the buffers have grown.
//
//   MotionFilter motion(MotionFilterOptions{}, 640, 480);
//   for (const cv::Mat& bgr : frames) {
//     motion.Process(bgr);
//     for (const cv::Rect& r : motion.regions()) Search(bgr(r));
//   }
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "server/base/status.h"

namespace cvbar {

struct MotionFilterOptions {
  // x: frames of still/not-still history per pixel, in [1, 8].
  int history_x = 4;
  // y: a pixel rejoins the background when still in >= y of the last x frames;
  // [1, x]. y < x tolerates noise flicker, but a pixel that was long still
  // and then changes once (the edge of a homogeneous object moving in) keeps
  // y still frames in its window and rejoins the background at once, so only
  // a one-frame sliver of the edge is seen; y == x keeps it x + 1 frames.
  int still_y = 4;
  // Compare B, G, R (max abs difference); false: compare the luma only.
  bool colour = true;
  // Delta1, grey levels: still when LCDiff < delta1; [1, 255].
  int delta1 = 10;
  // Delta2, grey levels: moving when BCDiff > delta2; [0, 254].
  int delta2 = 24;
  // Process every s-th pixel in x and y; [1, 8]. 2 is SIMD-specialised.
  int subsample = 2;
  // Longest gap (full-resolution pixels) the run fill closes between two
  // moving pixels of a row; 0 disables the run fill; [0, 4096].
  int max_run_px = 96;
  // Padding added around every moving region, full-resolution pixels; [0, 1024].
  int region_pad_px = 8;
  // Components with fewer moving (subsampled) pixels are not regions; [1, 1e6].
  int min_region_pixels = 3;

  // Names the first wrong field, e.g. "motion.still_y: must be <= motion.history_x".
  Status Check() const;
};

class MotionFilter {
 public:
  // width x height: the full-resolution image size. Options must pass Check()
  // (CVBAR_CHECK), sizes must be positive and at least subsample pixels.
  MotionFilter(const MotionFilterOptions& options, int width, int height);
  // Movable, not copyable: a copy would share the cv::Mat buffers.
  MotionFilter(const MotionFilter&) = delete;
  MotionFilter& operator=(const MotionFilter&) = delete;
  MotionFilter(MotionFilter&&) = default;
  MotionFilter& operator=(MotionFilter&&) = default;

  // Feeds the next frame: CV_8UC3 (BGR) or CV_8UC1 (grey), width x height
  // (CVBAR_CHECK). Updates background, moving mask and regions.
  void Process(const cv::Mat& image);
  // Forgets the background; the next frame re-initialises it.
  void Reset() { initialised_ = false; }

  // Moving mask at the subsampled resolution (width/s x height/s), 255 = moving.
  const cv::Mat& moving_mask() const { return mask_; }
  // Background at the subsampled resolution, one plane per compared channel
  // (B, G, R in colour mode; else luma or grey): background(0) .. (planes()-1).
  const cv::Mat& background(int plane = 0) const { return background_[plane]; }
  int planes() const { return planes_; }
  // Moving regions of the last frame in full-resolution pixels, padded,
  // clipped to the image, pairwise neither overlapping nor touching.
  const std::vector<cv::Rect>& regions() const { return regions_; }
  // Moving pixels (after the run fill) in the last frame, subsampled resolution.
  int moving_pixel_count() const { return moving_count_; }
  const MotionFilterOptions& options() const { return options_; }
  int subsampled_width() const { return ws_; }
  int subsampled_height() const { return hs_; }

 private:
  struct Run {
    int y, x0, x1;  // subsampled pixels, inclusive
    int parent;     // union-find over runs
  };
  void ExtractPlanes(const cv::Mat& image, cv::Mat* planes) const;
  template <int kPlanes>
  void UpdateBackgroundAndMask();
  void FillRowsAndCollectRuns();
  void LabelRunsToRegions();
  int FindRoot(int i);

  MotionFilterOptions options_;
  int width_, height_, ws_, hs_;
  bool initialised_ = false;
  int input_type_ = -1;  // type of the frames the background was built from
  int planes_ = 1;       // compared channels: 3 (colour) or 1 (luma, grey)
  // CV_8UC1 planes, ws x hs each.
  cv::Mat current_[3], last_[3], background_[3];
  cv::Mat history_, count_;  // still bits and their popcount
  cv::Mat mask_;
  int moving_count_ = 0;
  std::vector<Run> runs_;
  std::vector<int> row_first_run_;  // index of the first run of each row; hs_ + 1 entries
  std::vector<int> root_slot_;
  struct Component {
    int x0, y0, x1, y1, pixels;
  };
  std::vector<Component> components_;
  std::vector<cv::Rect> regions_;
};

// Merges rectangles that overlap or touch (edge-adjacent, or diagonal
// neighbours) into their bounding boxes, after clipping each to `bounds`
// (empty ones are dropped), until the set is pairwise separated by at least
// one pixel. In place; reuses the vector's storage.
void MergeTouchingRects(std::vector<cv::Rect>* rects, const cv::Rect& bounds);

}  // namespace cvbar
