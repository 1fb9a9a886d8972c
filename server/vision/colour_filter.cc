#include "server/vision/colour_filter.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <opencv2/core/hal/intrin.hpp>

namespace cvbar {
namespace {

constexpr int kLutBits = 5;
constexpr int kLutShift = 8 - kLutBits;
constexpr int kLutSize = 1 << (3 * kLutBits);

inline int LutIndex(const uint8_t* bgr) {
  return ((bgr[0] >> kLutShift) << (2 * kLutBits)) | ((bgr[1] >> kLutShift) << kLutBits) |
         (bgr[2] >> kLutShift);
}

bool InRange(double v, double lo, double hi) { return v >= lo && v <= hi; }

Status ColourRangeError(const char* field, const char* range) {
  return InvalidArgument(std::string("colour.") + field + ": must be in " + range);
}

// Sums of B, G, R over a sparse grid: as many samples as a grid of `step`,
// taken every step / 2 pixels along every 2 * step-th row. A row costs its
// cache lines whatever the step along it, and a fresh frame is not in cache,
// so fewer, denser rows halve the memory traffic for the same sample count.
void GridSums(const cv::Mat& bgr, int step, double* sb, double* sg, double* sr, double* n) {
  const int step_x = std::max(1, step / 2), step_y = 2 * step;
  uint64_t b = 0, g = 0, r = 0, count = 0;
  for (int y = step / 2; y < bgr.rows; y += step_y) {
    const uint8_t* row = bgr.ptr<uint8_t>(y);
    uint32_t rb = 0, rg = 0, rr = 0, rn = 0;
    for (int x = step_x / 2; x < bgr.cols; x += step_x) {
      const uint8_t* p = row + 3 * x;
      rb += p[0];
      rg += p[1];
      rr += p[2];
      ++rn;
    }
    b += rb;
    g += rg;
    r += rr;
    count += rn;
  }
  *sb = static_cast<double>(b);
  *sg = static_cast<double>(g);
  *sr = static_cast<double>(r);
  *n = static_cast<double>(count);
}

IlluminationGains GainsFor(double mb, double mg, double mr, double max_gain) {
  IlluminationGains gains;
  const double grey = (mb + mg + mr) / 3.0;
  if (grey < 1.0) return gains;  // black frame: no information
  const double lo = 1.0 / max_gain;
  auto gain = [&](double m) { return m < 1e-3 ? max_gain : std::clamp(grey / m, lo, max_gain); };
  gains.b = gain(mb);
  gains.g = gain(mg);
  gains.r = gain(mr);
  return gains;
}

double Percentile(std::vector<double>* v, double p) {
  CVBAR_CHECK(!v->empty());
  const size_t k = std::min(v->size() - 1, static_cast<size_t>(p * (v->size() - 1) + 0.5));
  std::nth_element(v->begin(), v->begin() + k, v->end());
  return (*v)[k];
}

double WrapHue(double h) {
  h = std::fmod(h, 180.0);
  return h < 0.0 ? h + 180.0 : h;
}

}  // namespace

bool MarkerColour::Contains(double h, double s, double v) const {
  if (s < sat_min || v < val_min) return false;
  if (hue_min <= hue_max) return h >= hue_min && h <= hue_max;
  return h >= hue_min || h <= hue_max;
}

Status MarkerColour::Check() const {
  const std::string prefix = "marker '" + name + "'.";
  if (name.empty()) return InvalidArgument("marker.name: must not be empty");
  if (!InRange(hue_min, 0.0, 180.0))
    return InvalidArgument(prefix + "hue_min: must be in [0, 180]");
  if (!InRange(hue_max, 0.0, 180.0))
    return InvalidArgument(prefix + "hue_max: must be in [0, 180]");
  if (!InRange(sat_min, 0.0, 255.0))
    return InvalidArgument(prefix + "sat_min: must be in [0, 255]");
  if (!InRange(val_min, 0.0, 255.0))
    return InvalidArgument(prefix + "val_min: must be in [0, 255]");
  return OkStatus();
}

const std::vector<std::string>& MarkerColourNames() {
  static const std::vector<std::string> kNames = {"red",  "orange", "yellow", "green",
                                                  "cyan", "blue",   "magenta"};
  return kNames;
}

Result<MarkerColour> NamedMarkerColour(const std::string& name) {
  // Hue ranges leave small gaps between neighbours so that a noisy pixel on a
  // shaded ball is dropped rather than given to the neighbouring colour. The
  // warm colours need more saturation to keep skin and wood out; blue needs
  // it to keep blue-grey cloth out: a shirt of saturation ~70 reaches ~95
  // under a warm room's grey-world gains (blue x1.09, red x0.93) and ~125
  // with sensor noise in its shadows, where at sat_min 100 its speckle formed
  // blobs that matched across cameras (colour_filter_test). A blue marker's
  // pixels stay above ~170 but for the edge pixels mixed with the background,
  // which the blob filter's edge fit does not need.
  struct Preset {
    const char* name;
    double hue_min, hue_max, sat_min, val_min;
  };
  static const Preset kPresets[] = {
      {"red", 170, 7, 130, 50},       {"orange", 10, 19, 150, 60}, {"yellow", 23, 36, 130, 60},
      {"green", 42, 85, 100, 40},     {"cyan", 88, 100, 100, 50},  {"blue", 104, 128, 140, 40},
      {"magenta", 140, 165, 100, 50},
  };
  for (const Preset& p : kPresets) {
    if (name == p.name) return MarkerColour{p.name, p.hue_min, p.hue_max, p.sat_min, p.val_min};
  }
  return NotFound("marker colour '" + name +
                  "': not a preset (red, orange, yellow, green, cyan, blue, magenta)");
}

void CorrectedHsv(double b, double g, double r, const IlluminationGains& gains, double* h,
                  double* s, double* v) {
  b = std::min(255.0, b * gains.b);
  g = std::min(255.0, g * gains.g);
  r = std::min(255.0, r * gains.r);
  const double mx = std::max({b, g, r}), mn = std::min({b, g, r});
  const double d = mx - mn;
  *v = mx;
  *s = mx > 0.0 ? 255.0 * d / mx : 0.0;
  double hd = 0.0;  // degrees
  if (d > 0.0) {
    if (mx == r) {
      hd = 60.0 * (g - b) / d;
    } else if (mx == g) {
      hd = 120.0 + 60.0 * (b - r) / d;
    } else {
      hd = 240.0 + 60.0 * (r - g) / d;
    }
    if (hd < 0.0) hd += 360.0;
  }
  *h = hd / 2.0;
  if (*h >= 180.0) *h -= 180.0;
}

Status ColourFilterOptions::Check() const {
  if (grey_world_step_px < 1 || grey_world_step_px > 256)
    return ColourRangeError("grey_world_step_px", "[1, 256]");
  if (!(grey_world_smoothing > 0.0 && grey_world_smoothing <= 1.0))
    return ColourRangeError("grey_world_smoothing", "(0, 1]");
  if (!InRange(max_gain, 1.0, 8.0)) return ColourRangeError("max_gain", "[1, 8]");
  if (!InRange(lut_rebuild_change, 0.0, 1.0))
    return ColourRangeError("lut_rebuild_change", "[0, 1]");
  return OkStatus();
}

ColourFilter::ColourFilter(const ColourFilterOptions& options, std::vector<MarkerColour> markers)
    : options_(options), lut_(kLutSize, 0) {
  CVBAR_CHECK(options_.Check().ok());
  SetMarkers(std::move(markers));
}

void ColourFilter::SetMarkers(std::vector<MarkerColour> markers) {
  CVBAR_CHECK(markers.size() <= 254);
  for (const MarkerColour& m : markers) CVBAR_CHECK(m.Check().ok());
  markers_ = std::move(markers);
  lut_valid_ = false;
}

IlluminationGains ColourFilter::EstimateGains(const cv::Mat& bgr, int step_px, double max_gain) {
  if (bgr.empty() || bgr.type() != CV_8UC3) return {};
  double sb, sg, sr, n;
  GridSums(bgr, std::max(1, step_px), &sb, &sg, &sr, &n);
  if (n == 0.0) return {};
  return GainsFor(sb / n, sg / n, sr / n, max_gain);
}

void ColourFilter::UpdateIllumination(const cv::Mat& bgr) {
  if (!options_.grey_world) return;
  CVBAR_CHECK(bgr.type() == CV_8UC3);
  double sb, sg, sr, n;
  GridSums(bgr, options_.grey_world_step_px, &sb, &sg, &sr, &n);
  if (n == 0.0) return;
  sb /= n;
  sg /= n;
  sr /= n;
  if (!have_means_) {
    mean_b_ = sb;
    mean_g_ = sg;
    mean_r_ = sr;
    have_means_ = true;
  } else {
    const double a = options_.grey_world_smoothing;
    mean_b_ += a * (sb - mean_b_);
    mean_g_ += a * (sg - mean_g_);
    mean_r_ += a * (sr - mean_r_);
  }
  GainsFromMeans();
}

void ColourFilter::GainsFromMeans() {
  gains_ = GainsFor(mean_b_, mean_g_, mean_r_, options_.max_gain);
}

void ColourFilter::ResetIllumination() {
  have_means_ = false;
  gains_ = IlluminationGains{};
}

void ColourFilter::EnsureLut() {
  if (lut_valid_) {
    const double change =
        std::max({std::abs(gains_.b / lut_gains_.b - 1.0), std::abs(gains_.g / lut_gains_.g - 1.0),
                  std::abs(gains_.r / lut_gains_.r - 1.0)});
    if (change <= options_.lut_rebuild_change) return;
  }
  BuildLut();
}

void ColourFilter::BuildLut() {
  constexpr int kCells = 1 << kLutBits;
  constexpr double kHalf = 0.5 * ((1 << kLutShift) - 1);
  int floor = 255;
  for (int bi = 0; bi < kCells; ++bi) {
    for (int gi = 0; gi < kCells; ++gi) {
      for (int ri = 0; ri < kCells; ++ri) {
        double h, s, v;
        CorrectedHsv((bi << kLutShift) + kHalf, (gi << kLutShift) + kHalf,
                     (ri << kLutShift) + kHalf, gains_, &h, &s, &v);
        uint8_t label = 0;
        for (size_t k = 0; k < markers_.size(); ++k) {
          if (markers_[k].Contains(h, s, v)) {
            label = static_cast<uint8_t>(k + 1);
            break;
          }
        }
        lut_[(bi << (2 * kLutBits)) | (gi << kLutBits) | ri] = label;
        if (label != 0) {
          // Smallest raw chroma of any colour inside this cell.
          const int lo = std::max({bi, gi, ri}) << kLutShift;
          const int hi = ((std::min({bi, gi, ri}) + 1) << kLutShift) - 1;
          floor = std::min(floor, std::max(0, lo - hi));
        }
      }
    }
  }
  chroma_floor_ = static_cast<uint8_t>(floor);
  lut_gains_ = gains_;
  lut_valid_ = true;
  ++lut_builds_;
}

int ColourFilter::Label(uint8_t b, uint8_t g, uint8_t r) {
  EnsureLut();
  const uint8_t p[3] = {b, g, r};
  return lut_[LutIndex(p)];
}

void ColourFilter::Classify(const cv::Mat& bgr, const std::vector<cv::Rect>& rois,
                            cv::Mat* labels) {
  CVBAR_CHECK(bgr.type() == CV_8UC3);
  CVBAR_CHECK(labels->type() == CV_8UC1 && labels->size() == bgr.size());
  EnsureLut();
  const uint8_t* lut = lut_.data();
  const cv::Rect bounds(0, 0, bgr.cols, bgr.rows);
  for (const cv::Rect& roi_in : rois) {
    const cv::Rect roi = roi_in & bounds;
    if (roi.area() <= 0) continue;
    for (int y = roi.y; y < roi.y + roi.height; ++y) {
      const uint8_t* src = bgr.ptr<uint8_t>(y) + 3 * roi.x;
      uint8_t* dst = labels->ptr<uint8_t>(y) + roi.x;
      const int n = roi.width;
      int i = 0;
#if CV_SIMD128
      const cv::v_uint8x16 floor_minus_1 =
          cv::v_setall_u8(static_cast<uint8_t>(std::max(0, chroma_floor_ - 1)));
      const bool skip_possible = chroma_floor_ > 0;
      for (; i + 16 <= n; i += 16) {
        const uint8_t* p = src + 3 * i;
        if (skip_possible) {
          cv::v_uint8x16 b, g, r;
          cv::v_load_deinterleave(p, b, g, r);
          const cv::v_uint8x16 chroma =
              cv::v_max(b, cv::v_max(g, r)) - cv::v_min(b, cv::v_min(g, r));
          if (!cv::v_check_any(chroma > floor_minus_1)) {
            cv::v_store(dst + i, cv::v_setzero_u8());
            continue;
          }
        }
        for (int k = 0; k < 16; ++k) dst[i + k] = lut[LutIndex(p + 3 * k)];
      }
#endif
      for (; i < n; ++i) dst[i] = lut[LutIndex(src + 3 * i)];
    }
  }
}

Result<MarkerColour> FitMarkerColour(const cv::Mat& bgr, cv::Rect rect, const std::string& name,
                                     const IlluminationGains& gains) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    return InvalidArgument("FitMarkerColour: image must be a non-empty BGR (CV_8UC3) image");
  if (name.empty()) return InvalidArgument("FitMarkerColour: name must not be empty");
  if (rect.area() <= 0 || (rect & cv::Rect(0, 0, bgr.cols, bgr.rows)) != rect)
    return InvalidArgument("FitMarkerColour: rect must be non-empty and inside the " +
                           std::to_string(bgr.cols) + "x" + std::to_string(bgr.rows) + " image");
  constexpr double kSatFloor = 60.0, kValFloor = 30.0;
  struct Hsv {
    double h, s, v;
  };
  std::vector<Hsv> px;
  px.reserve(rect.area());
  double hist[180] = {};
  for (int y = rect.y; y < rect.y + rect.height; ++y) {
    const uint8_t* row = bgr.ptr<uint8_t>(y);
    for (int x = rect.x; x < rect.x + rect.width; ++x) {
      const uint8_t* p = row + 3 * x;
      Hsv c;
      CorrectedHsv(p[0], p[1], p[2], gains, &c.h, &c.s, &c.v);
      if (c.s < kSatFloor || c.v < kValFloor) continue;
      px.push_back(c);
      hist[std::min(179, static_cast<int>(c.h))] += c.s;
    }
  }
  constexpr size_t kMinPixels = 20;
  if (px.size() < kMinPixels)
    return FailedPrecondition("FitMarkerColour: only " + std::to_string(px.size()) +
                              " saturated pixels in the rect (need " + std::to_string(kMinPixels) +
                              ")");
  // Dominant hue: peak of the saturation-weighted histogram smoothed over
  // +-3 bins, circularly.
  int peak = 0;
  double best = -1.0;
  for (int i = 0; i < 180; ++i) {
    double acc = 0.0;
    for (int d = -3; d <= 3; ++d) acc += hist[(i + d + 180) % 180];
    if (acc > best) {
      best = acc;
      peak = i;
    }
  }
  // Hue offsets from the peak in (-90, 90], keeping the pixels of that mode.
  constexpr double kModeHalfWidth = 25.0;
  std::vector<double> dh, sat, val;
  for (const Hsv& c : px) {
    double d = c.h - (peak + 0.5);
    if (d > 90.0) d -= 180.0;
    if (d <= -90.0) d += 180.0;
    if (std::abs(d) > kModeHalfWidth) continue;
    dh.push_back(d);
    sat.push_back(c.s);
    val.push_back(c.v);
  }
  if (dh.size() < kMinPixels)
    return FailedPrecondition("FitMarkerColour: no dominant hue among the saturated pixels");
  constexpr double kHueMargin = 4.0;
  const double lo = Percentile(&dh, 0.02) - kHueMargin;
  const double hi = Percentile(&dh, 0.98) + kHueMargin;
  MarkerColour m;
  m.name = name;
  m.hue_min = WrapHue(peak + 0.5 + lo);
  m.hue_max = WrapHue(peak + 0.5 + hi);
  m.sat_min = std::clamp(Percentile(&sat, 0.05) - 25.0, kSatFloor, 240.0);
  m.val_min = std::clamp(0.6 * Percentile(&val, 0.05), kValFloor, 200.0);
  return m;
}

}  // namespace cvbar
