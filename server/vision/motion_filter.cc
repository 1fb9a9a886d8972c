#include "server/vision/motion_filter.h"

#include <algorithm>
#include <cstring>
#include <opencv2/core/hal/intrin.hpp>
#include <string>

namespace cvbar {
namespace {

Status RangeError(const char* field, int lo, int hi) {
  return InvalidArgument(std::string("motion.") + field + ": must be in [" + std::to_string(lo) +
                         ", " + std::to_string(hi) + "]");
}

// Rectangles a and b overlap or touch (including diagonal contact).
bool Touching(const cv::Rect& a, const cv::Rect& b) {
  return a.x <= b.x + b.width && b.x <= a.x + a.width && a.y <= b.y + b.height &&
         b.y <= a.y + a.height;
}

}  // namespace

Status MotionFilterOptions::Check() const {
  if (history_x < 1 || history_x > 8) return RangeError("history_x", 1, 8);
  if (still_y < 1) return RangeError("still_y", 1, 8);
  if (still_y > history_x) return InvalidArgument("motion.still_y: must be <= motion.history_x");
  if (delta1 < 1 || delta1 > 255) return RangeError("delta1", 1, 255);
  if (delta2 < 0 || delta2 > 254) return RangeError("delta2", 0, 254);
  if (subsample < 1 || subsample > 8) return RangeError("subsample", 1, 8);
  if (max_run_px < 0 || max_run_px > 4096) return RangeError("max_run_px", 0, 4096);
  if (region_pad_px < 0 || region_pad_px > 1024) return RangeError("region_pad_px", 0, 1024);
  if (min_region_pixels < 1 || min_region_pixels > 1000000)
    return RangeError("min_region_pixels", 1, 1000000);
  return OkStatus();
}

void MergeTouchingRects(std::vector<cv::Rect>* rects, const cv::Rect& bounds) {
  std::vector<cv::Rect>& r = *rects;
  size_t n = 0;
  for (const cv::Rect& rect : r) {
    cv::Rect c = rect & bounds;
    if (c.area() > 0) r[n++] = c;
  }
  r.resize(n);
  // Few rectangles (tens): the quadratic merge is cheaper than any index.
  bool merged = true;
  while (merged) {
    merged = false;
    for (size_t i = 0; i < r.size(); ++i) {
      for (size_t j = i + 1; j < r.size();) {
        if (Touching(r[i], r[j])) {
          r[i] |= r[j];
          r[j] = r.back();
          r.pop_back();
          merged = true;
        } else {
          ++j;
        }
      }
    }
  }
}

MotionFilter::MotionFilter(const MotionFilterOptions& options, int width, int height)
    : options_(options), width_(width), height_(height) {
  CVBAR_CHECK(options_.Check().ok());
  CVBAR_CHECK(width >= options_.subsample && height >= options_.subsample);
  ws_ = width / options_.subsample;
  hs_ = height / options_.subsample;
  for (int c = 0; c < 3; ++c) {
    current_[c].create(hs_, ws_, CV_8UC1);
    last_[c].create(hs_, ws_, CV_8UC1);
    background_[c] = cv::Mat::zeros(hs_, ws_, CV_8UC1);
  }
  history_ = cv::Mat::zeros(hs_, ws_, CV_8UC1);
  count_ = cv::Mat::zeros(hs_, ws_, CV_8UC1);
  mask_ = cv::Mat::zeros(hs_, ws_, CV_8UC1);
  row_first_run_.resize(hs_ + 1);
}

void MotionFilter::ExtractPlanes(const cv::Mat& image, cv::Mat* planes) const {
  const int s = options_.subsample;
  const bool colour = image.type() == CV_8UC3 && options_.colour;
  for (int y = 0; y < hs_; ++y) {
    const uint8_t* src = image.ptr<uint8_t>(y * s);
    // Skipping rows breaks the hardware prefetcher's stream at every row, and
    // a fresh camera frame is never in cache: the SIMD loops ask for the same
    // span of the next sampled row as they go.
    const uint8_t* next = image.ptr<uint8_t>(std::min(y + 1, hs_ - 1) * s);
    uint8_t* d0 = planes[0].ptr<uint8_t>(y);
    int x = 0;
    if (colour) {
      uint8_t* d1 = planes[1].ptr<uint8_t>(y);
      uint8_t* d2 = planes[2].ptr<uint8_t>(y);
#if CV_SIMD128
      if (s == 1) {
        for (; x + 16 <= ws_; x += 16) {
          cv::v_uint8x16 b, g, r;
          cv::v_load_deinterleave(src + 3 * x, b, g, r);
          cv::v_store(d0 + x, b);
          cv::v_store(d1 + x, g);
          cv::v_store(d2 + x, r);
        }
      } else if (s == 2) {
        // 32 source pixels -> 16 samples: deinterleave two blocks of 16 and
        // keep the even lanes by masking the low byte of each 16-bit lane.
        const cv::v_uint16x8 low = cv::v_setall_u16(0x00ff);
        for (; x + 16 <= ws_; x += 16) {
          __builtin_prefetch(next + 6 * x);
          __builtin_prefetch(next + 6 * x + 64);
          cv::v_uint8x16 b0, g0, r0, b1, g1, r1;
          cv::v_load_deinterleave(src + 6 * x, b0, g0, r0);
          cv::v_load_deinterleave(src + 6 * x + 48, b1, g1, r1);
          cv::v_store(d0 + x, cv::v_pack(cv::v_reinterpret_as_u16(b0) & low,
                                         cv::v_reinterpret_as_u16(b1) & low));
          cv::v_store(d1 + x, cv::v_pack(cv::v_reinterpret_as_u16(g0) & low,
                                         cv::v_reinterpret_as_u16(g1) & low));
          cv::v_store(d2 + x, cv::v_pack(cv::v_reinterpret_as_u16(r0) & low,
                                         cv::v_reinterpret_as_u16(r1) & low));
        }
      }
#endif
      for (; x < ws_; ++x) {
        const uint8_t* p = src + 3 * s * x;
        d0[x] = p[0];
        d1[x] = p[1];
        d2[x] = p[2];
      }
    } else if (image.type() == CV_8UC3) {
#if CV_SIMD128
      const cv::v_uint16x8 two = cv::v_setall_u16(2);
      if (s == 1) {
        for (; x + 16 <= ws_; x += 16) {
          cv::v_uint8x16 b, g, r;
          cv::v_load_deinterleave(src + 3 * x, b, g, r);
          cv::v_uint16x8 b0, b1, g0, g1, r0, r1;
          cv::v_expand(b, b0, b1);
          cv::v_expand(g, g0, g1);
          cv::v_expand(r, r0, r1);
          cv::v_uint16x8 l0 = (b0 + g0 + g0 + r0 + two) >> 2;
          cv::v_uint16x8 l1 = (b1 + g1 + g1 + r1 + two) >> 2;
          cv::v_store(d0 + x, cv::v_pack(l0, l1));
        }
      } else if (s == 2) {
        const cv::v_uint16x8 low = cv::v_setall_u16(0x00ff);
        for (; x + 16 <= ws_; x += 16) {
          __builtin_prefetch(next + 6 * x);
          __builtin_prefetch(next + 6 * x + 64);
          cv::v_uint8x16 b0, g0, r0, b1, g1, r1;
          cv::v_load_deinterleave(src + 6 * x, b0, g0, r0);
          cv::v_load_deinterleave(src + 6 * x + 48, b1, g1, r1);
          cv::v_uint16x8 l0 =
              ((cv::v_reinterpret_as_u16(b0) & low) + ((cv::v_reinterpret_as_u16(g0) & low) << 1) +
               (cv::v_reinterpret_as_u16(r0) & low) + two) >>
              2;
          cv::v_uint16x8 l1 =
              ((cv::v_reinterpret_as_u16(b1) & low) + ((cv::v_reinterpret_as_u16(g1) & low) << 1) +
               (cv::v_reinterpret_as_u16(r1) & low) + two) >>
              2;
          cv::v_store(d0 + x, cv::v_pack(l0, l1));
        }
      }
#endif
      for (; x < ws_; ++x) {
        const uint8_t* p = src + 3 * s * x;
        d0[x] = static_cast<uint8_t>((p[0] + 2 * p[1] + p[2] + 2) >> 2);
      }
    } else {
#if CV_SIMD128
      if (s == 1) {
        std::memcpy(d0, src, ws_);
        x = ws_;
      } else if (s == 2) {
        const cv::v_uint16x8 low = cv::v_setall_u16(0x00ff);
        for (; x + 16 <= ws_; x += 16) {
          cv::v_uint16x8 a = cv::v_load(reinterpret_cast<const uint16_t*>(src + 2 * x)) & low;
          cv::v_uint16x8 b = cv::v_load(reinterpret_cast<const uint16_t*>(src + 2 * x + 16)) & low;
          cv::v_store(d0 + x, cv::v_pack(a, b));
        }
      }
#endif
      for (; x < ws_; ++x) d0[x] = src[s * x];
    }
  }
}

void MotionFilter::Process(const cv::Mat& image) {
  CVBAR_CHECK(image.cols == width_ && image.rows == height_);
  CVBAR_CHECK(image.type() == CV_8UC3 || image.type() == CV_8UC1);
  if (image.type() != input_type_) initialised_ = false;
  const int planes = image.type() == CV_8UC3 && options_.colour ? 3 : 1;
  for (int c = 0; c < planes; ++c) std::swap(current_[c], last_[c]);  // last_ = previous frame
  ExtractPlanes(image, current_);
  if (!initialised_) {
    for (int c = 0; c < planes; ++c) {
      current_[c].copyTo(background_[c]);
      current_[c].copyTo(last_[c]);
    }
    history_.setTo(0);
    count_.setTo(0);
    mask_.setTo(0);
    regions_.clear();
    moving_count_ = 0;
    planes_ = planes;
    input_type_ = image.type();
    initialised_ = true;
    return;
  }
  if (planes_ == 3) {
    UpdateBackgroundAndMask<3>();
  } else {
    UpdateBackgroundAndMask<1>();
  }
  FillRowsAndCollectRuns();
  LabelRunsToRegions();
}

template <int kPlanes>
void MotionFilter::UpdateBackgroundAndMask() {
  const int x_bits = options_.history_x;
  const uint8_t keep = static_cast<uint8_t>((1u << x_bits) - 1u);
  const uint8_t top = static_cast<uint8_t>(1u << (x_bits - 1));
  const uint8_t d1 = static_cast<uint8_t>(options_.delta1);
  const uint8_t d2 = static_cast<uint8_t>(options_.delta2);
  // count >= y  <=>  count > y - 1
  const uint8_t y_minus_1 = static_cast<uint8_t>(options_.still_y - 1);
  for (int y = 0; y < hs_; ++y) {
    const uint8_t* cur[kPlanes];
    const uint8_t* last[kPlanes];
    uint8_t* bg[kPlanes];
    for (int c = 0; c < kPlanes; ++c) {
      cur[c] = current_[c].ptr<uint8_t>(y);
      last[c] = last_[c].ptr<uint8_t>(y);
      bg[c] = background_[c].ptr<uint8_t>(y);
    }
    uint8_t* hist = history_.ptr<uint8_t>(y);
    uint8_t* cnt = count_.ptr<uint8_t>(y);
    uint8_t* mask = mask_.ptr<uint8_t>(y);
    int x = 0;
#if CV_SIMD128
    const cv::v_uint8x16 vd1 = cv::v_setall_u8(d1), vd2 = cv::v_setall_u8(d2);
    const cv::v_uint8x16 vkeep = cv::v_setall_u8(keep), vtop = cv::v_setall_u8(top);
    const cv::v_uint8x16 vone = cv::v_setall_u8(1), vy = cv::v_setall_u8(y_minus_1);
    for (; x + 16 <= ws_; x += 16) {
      cv::v_uint8x16 c[kPlanes], b[kPlanes];
      cv::v_uint8x16 bc = cv::v_setzero_u8(), lc = cv::v_setzero_u8();
      for (int k = 0; k < kPlanes; ++k) {
        c[k] = cv::v_load(cur[k] + x);
        b[k] = cv::v_load(bg[k] + x);
        bc = cv::v_max(bc, cv::v_absdiff(c[k], b[k]));
        lc = cv::v_max(lc, cv::v_absdiff(c[k], cv::v_load(last[k] + x)));
      }
      const cv::v_uint8x16 moving = bc > vd2;
      const cv::v_uint8x16 still = lc < vd1;  // 0xff / 0
      cv::v_uint8x16 h = cv::v_load(hist + x);
      const cv::v_uint8x16 falling = (h & vtop) == vtop;  // the bit leaving the window
      h = (cv::v_add_wrap(h, h) | (still & vone)) & vkeep;
      // Masks are 0xff == -1: count + still_bit - falling_bit.
      const cv::v_uint8x16 n = cv::v_add_wrap(cv::v_sub_wrap(cv::v_load(cnt + x), still), falling);
      const cv::v_uint8x16 update = n > vy;
      cv::v_store(hist + x, h);
      cv::v_store(cnt + x, n);
      for (int k = 0; k < kPlanes; ++k) cv::v_store(bg[k] + x, cv::v_select(update, c[k], b[k]));
      cv::v_store(mask + x, moving);
    }
#endif
    for (; x < ws_; ++x) {
      int bc = 0, lc = 0;
      for (int k = 0; k < kPlanes; ++k) {
        bc = std::max(bc, std::abs(cur[k][x] - bg[k][x]));
        lc = std::max(lc, std::abs(cur[k][x] - last[k][x]));
      }
      const int still = lc < d1 ? 1 : 0;
      const int falling = (hist[x] & top) ? 1 : 0;
      hist[x] = static_cast<uint8_t>(((hist[x] << 1) | still) & keep);
      cnt[x] = static_cast<uint8_t>(cnt[x] + still - falling);
      if (cnt[x] > y_minus_1) {
        for (int k = 0; k < kPlanes; ++k) bg[k][x] = cur[k][x];
      }
      mask[x] = bc > d2 ? 255 : 0;
    }
  }
}

void MotionFilter::FillRowsAndCollectRuns() {
  const int s = options_.subsample;
  // Longest fillable gap in subsampled pixels.
  const int max_gap = options_.max_run_px / s;
  runs_.clear();
  moving_count_ = 0;
  for (int y = 0; y < hs_; ++y) {
    row_first_run_[y] = static_cast<int>(runs_.size());
    uint8_t* mask = mask_.ptr<uint8_t>(y);
    int last = -2;       // previous moving pixel of this row
    int run_start = -1;  // first pixel of the run being built
    auto visit = [&](int i) {
      const int gap = i - last - 1;
      if (run_start >= 0 && gap <= max_gap) {
        // Close the gap: the run between two moving pixels is moving. A gap
        // at the row's end never gets here (the margin drops it).
        if (gap > 0) std::memset(mask + last + 1, 255, gap);
      } else {
        if (run_start >= 0) runs_.push_back({y, run_start, last, -1});
        run_start = i;
      }
      last = i;
    };
    int x = 0;
#if CV_SIMD128
    for (; x + 16 <= ws_; x += 16) {
      unsigned bits = static_cast<unsigned>(cv::v_signmask(cv::v_load(mask + x)));
      while (bits != 0) {
        visit(x + __builtin_ctz(bits));
        bits &= bits - 1;
      }
    }
#endif
    for (; x < ws_; ++x) {
      if (mask[x]) visit(x);
    }
    if (run_start >= 0) runs_.push_back({y, run_start, last, -1});
  }
  row_first_run_[hs_] = static_cast<int>(runs_.size());
  for (const Run& r : runs_) moving_count_ += r.x1 - r.x0 + 1;
}

int MotionFilter::FindRoot(int i) {
  while (runs_[i].parent != i) {
    runs_[i].parent = runs_[runs_[i].parent].parent;
    i = runs_[i].parent;
  }
  return i;
}

void MotionFilter::LabelRunsToRegions() {
  regions_.clear();
  components_.clear();
  const int n = static_cast<int>(runs_.size());
  for (int i = 0; i < n; ++i) runs_[i].parent = i;
  // 8-connected union of runs in consecutive rows (two-pointer sweep; runs of a
  // row are sorted by x).
  for (int y = 1; y < hs_; ++y) {
    int p = row_first_run_[y - 1];
    const int p_end = row_first_run_[y];
    for (int c = row_first_run_[y]; c < row_first_run_[y + 1]; ++c) {
      const Run& run = runs_[c];
      while (p < p_end && runs_[p].x1 + 1 < run.x0) ++p;
      for (int q = p; q < p_end && runs_[q].x0 <= run.x1 + 1; ++q) {
        const int a = FindRoot(c), b = FindRoot(q);
        if (a != b) runs_[std::max(a, b)].parent = std::min(a, b);
      }
    }
  }
  root_slot_.assign(n, -1);
  for (int i = 0; i < n; ++i) {
    const int root = FindRoot(i);
    const Run& r = runs_[i];
    int& slot = root_slot_[root];
    if (slot < 0) {
      slot = static_cast<int>(components_.size());
      components_.push_back({r.x0, r.y, r.x1, r.y, 0});
    }
    Component& c = components_[slot];
    c.x0 = std::min(c.x0, r.x0);
    c.x1 = std::max(c.x1, r.x1);
    c.y0 = std::min(c.y0, r.y);
    c.y1 = std::max(c.y1, r.y);
    c.pixels += r.x1 - r.x0 + 1;
  }
  const int s = options_.subsample, pad = options_.region_pad_px;
  for (const Component& c : components_) {
    if (c.pixels < options_.min_region_pixels) continue;
    const int x0 = c.x0 * s - pad, y0 = c.y0 * s - pad;
    const int x1 = (c.x1 + 1) * s + pad, y1 = (c.y1 + 1) * s + pad;  // exclusive
    regions_.emplace_back(x0, y0, x1 - x0, y1 - y0);
  }
  MergeTouchingRects(&regions_, cv::Rect(0, 0, width_, height_));
}

}  // namespace cvbar
