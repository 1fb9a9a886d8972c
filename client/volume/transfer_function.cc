#include "client/volume/transfer_function.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "server/base/file_util.h"

namespace cvbar {

TransferFunction::TransferFunction() { entries_.fill(Eigen::Vector4f::Zero()); }

TransferFunction TransferFunction::FromPoints(const std::vector<Point>& points) {
  CVBAR_CHECK(!points.empty());
  for (size_t i = 1; i < points.size(); ++i) CVBAR_CHECK(points[i - 1].value <= points[i].value);
  TransferFunction tf;
  for (int e = 0; e < kEntries; ++e) {
    const double x = e / double(kEntries - 1);
    if (x <= points.front().value) {
      tf.entries_[e] = points.front().rgba;
    } else if (x >= points.back().value) {
      tf.entries_[e] = points.back().rgba;
    } else {
      size_t k = 1;
      while (points[k].value < x) ++k;
      const Point& a = points[k - 1];
      const Point& b = points[k];
      const double span = b.value - a.value;
      const float t = span > 0 ? static_cast<float>((x - a.value) / span) : 1.0f;
      tf.entries_[e] = a.rgba + t * (b.rgba - a.rgba);
    }
  }
  return tf;
}

namespace {
std::vector<TransferFunction::Point> MriHeadTable();
}

TransferFunction TransferFunction::MriHead() { return FromPoints(MriHeadTable()); }

namespace {
std::vector<TransferFunction::Point> MriHeadTable() {
  // Colin27 (T1): air and noise < 0.1, CSF/bone/skin 0.1-0.27, grey matter
  // around 0.33, white matter around 0.44, scalp fat and vessels above 0.5.
  return {
      {0.00, {0.00f, 0.00f, 0.00f, 0.000f}},
      {0.10, {0.00f, 0.00f, 0.00f, 0.000f}},
      {0.14, {0.55f, 0.35f, 0.28f, 0.003f}},  // skin, muscle, soft tissue: faint
      {0.25, {0.65f, 0.42f, 0.35f, 0.006f}},
      {0.30, {0.85f, 0.50f, 0.50f, 0.015f}},  // grey matter
      {0.36, {0.95f, 0.62f, 0.60f, 0.030f}},
      {0.42, {1.00f, 0.92f, 0.85f, 0.100f}},  // white matter: bright, dense
      {0.46, {1.00f, 0.97f, 0.92f, 0.150f}},
      {0.50, {0.90f, 0.80f, 0.60f, 0.010f}},  // fat, vessels: faint again
      {1.00, {0.90f, 0.85f, 0.70f, 0.010f}},
  };
}

// MriHead's table with its 0..1 stretched onto [lo, hi].
TransferFunction MriHeadPoints(double lo, double hi) {
  std::vector<TransferFunction::Point> p = MriHeadTable();
  for (auto& q : p) q.value = lo + q.value * (hi - lo);
  return TransferFunction::FromPoints(p);
}
}  // namespace

TransferFunction TransferFunction::Ramp(double lo, double hi, float max_alpha) {
  CVBAR_CHECK(0 <= lo && lo < hi && hi <= 1);
  auto at = [&](double t) { return lo + t * (hi - lo); };
  const float a = max_alpha;
  return FromPoints({
      {at(0.00), {0.35f, 0.10f, 0.08f, 0.0f}},
      {at(0.35), {0.75f, 0.35f, 0.25f, 0.12f * a}},
      {at(0.70), {0.95f, 0.62f, 0.42f, 0.50f * a}},
      {at(1.00), {1.00f, 0.85f, 0.68f, a}},
  });
}

TransferFunction TransferFunction::ForStep(double step_voxels) const {
  CVBAR_CHECK(step_voxels > 0);
  TransferFunction tf = *this;
  for (auto& e : tf.entries_) {
    const double a = std::clamp<double>(e.w(), 0.0, 1.0);
    e.w() = static_cast<float>(1.0 - std::pow(1.0 - a, step_voxels));
  }
  return tf;
}

float TransferFunction::MaxAlpha(int lo, int hi) const {
  CVBAR_CHECK(0 <= lo && lo <= hi && hi < kEntries);
  float m = 0;
  for (int i = lo; i <= hi; ++i) m = std::max(m, entries_[i].w());
  return m;
}

const char* TfPresetName(TfPreset preset) {
  switch (preset) {
    case TfPreset::kAuto:
      return "auto";
    case TfPreset::kMriHead:
      return "mri-head";
    case TfPreset::kMriBrain:
      return "mri-brain";
    case TfPreset::kCtSoftTissue:
      return "ct-soft-tissue";
    case TfPreset::kCtBone:
      return "ct-bone";
  }
  return "auto";
}

Result<TfPreset> ParseTfPreset(const std::string& name) {
  for (TfPreset p : {TfPreset::kAuto, TfPreset::kMriHead, TfPreset::kMriBrain,
                     TfPreset::kCtSoftTissue, TfPreset::kCtBone}) {
    if (name == TfPresetName(p)) return p;
  }
  return InvalidArgument("'" + name + "' is not auto|mri-head|mri-brain|ct-soft-tissue|ct-bone");
}

HistogramWindow AnalyseHistogram(const Volume& volume) {
  std::array<double, 256> hist{};
  for (uint8_t x : volume.voxels) hist[x] += 1;
  // 5-bin box smoothing, so single empty bins of a noisy mode are no valley.
  std::array<double, 256> smooth{};
  for (int b = 0; b < 256; ++b) {
    for (int d = -2; d <= 2; ++d) smooth[b] += hist[std::clamp(b + d, 0, 255)];
  }
  // Background: the dominant mode of the lower half, then downhill to its
  // first valley (a plateau of empty bins counts as downhill).
  int mode = int(std::max_element(smooth.begin(), smooth.begin() + 128) - smooth.begin());
  int bg = mode;
  while (bg + 1 < 255 && smooth[bg + 1] <= smooth[bg]) ++bg;
  HistogramWindow w;
  double fg = 0;
  for (int b = bg + 1; b < 256; ++b) fg += hist[b];
  w.background_max = bg / 255.0;
  w.foreground_fraction = volume.voxels.empty() ? 0 : fg / double(volume.voxels.size());
  if (fg <= 0) return w;  // all background: the whole range
  auto percentile = [&](double q) {
    double cum = 0;
    for (int b = bg + 1; b < 256; ++b) {
      cum += hist[b];
      if (cum >= q * fg) return b;
    }
    return 255;
  };
  const int lo = percentile(0.01), hi = percentile(0.995);
  w.low = lo / 255.0;
  w.high = std::max(hi, lo + 1) / 255.0;
  return w;
}

namespace {

double Normalise(const Volume& v, double x) {
  return (x - v.window_low) / (v.window_high - v.window_low);
}

}  // namespace

Result<TransferFunction> ParseTransferFunctionText(const std::string& text, const std::string& name,
                                                   const Volume& volume, double window_low,
                                                   double window_high) {
  std::istringstream in(text);
  std::string line;
  bool data_units = false;
  std::vector<TransferFunction::Point> points;
  for (int n = 1; std::getline(in, line); ++n) {
    const std::string where = name + ":" + std::to_string(n) + ": ";
    if (size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream fields(line);
    std::vector<std::string> f;
    for (std::string w; fields >> w;) f.push_back(w);
    if (f.empty()) continue;
    if (f[0] == "units") {
      if (f.size() != 2 || (f[1] != "data" && f[1] != "normalised"))
        return InvalidArgument(where + "expected 'units data' or 'units normalised'");
      if (!points.empty()) return InvalidArgument(where + "'units' must come before the points");
      data_units = f[1] == "data";
      continue;
    }
    if (f.size() != 5) {
      return InvalidArgument(where + "expected 'value r g b a', got " + std::to_string(f.size()) +
                             " fields");
    }
    double x[5];
    for (int i = 0; i < 5; ++i) {
      char* end = nullptr;
      x[i] = std::strtod(f[i].c_str(), &end);
      if (end == f[i].c_str() || *end != 0 || !std::isfinite(x[i]))
        return InvalidArgument(where + "'" + f[i] + "' is not a number");
    }
    for (int i = 1; i < 5; ++i) {
      if (x[i] < 0 || x[i] > 1)
        return InvalidArgument(where + "'" + f[i] + "': colour and opacity must be in [0, 1]");
    }
    if (!data_units && (x[0] < 0 || x[0] > 1))
      return InvalidArgument(where + "'" + f[0] + "': a normalised value must be in [0, 1]");
    const double data = data_units ? x[0] : window_low + x[0] * (window_high - window_low);
    const double value = Normalise(volume, data);
    if (!points.empty() && value < points.back().value)
      return InvalidArgument(where + "values must ascend ('" + f[0] + "' after a larger one)");
    points.push_back({value, Eigen::Vector4f(float(x[1]), float(x[2]), float(x[3]), float(x[4]))});
  }
  if (points.empty()) return InvalidArgument(name + ": no points (want lines 'value r g b a')");
  return TransferFunction::FromPoints(points);
}

std::string Look::Describe() const {
  char text[256];
  std::snprintf(text, sizeof text, "look %s (%s, %s), window %.1f..%.1f data units",
                TfPresetName(preset), modality.c_str(), reason.c_str(), window_low, window_high);
  return text;
}

Result<Look> ChooseLook(const Volume& volume, const LookOptions& options) {
  Look look;
  const bool ct = volume.window_low <= -500 && volume.window_high >= 300;
  look.modality = ct ? "CT" : "MRI";
  look.preset = options.preset;
  if (look.preset == TfPreset::kAuto) look.preset = ct ? TfPreset::kCtBone : TfPreset::kMriBrain;
  auto data = [&](double n) {
    return volume.window_low + n * (volume.window_high - volume.window_low);
  };
  if (options.window) {
    const auto [lo, hi] = *options.window;
    if (!(std::isfinite(lo) && std::isfinite(hi) && lo < hi))
      return InvalidArgument("--window: need LO < HI");
    if (hi <= volume.window_low || lo >= volume.window_high) {
      char text[200];
      std::snprintf(text, sizeof text, "--window: %g,%g lies outside %s's data range %g..%g", lo,
                    hi, volume.source.c_str(), volume.window_low, volume.window_high);
      return InvalidArgument(text);
    }
    look.window_low = lo;
    look.window_high = hi;
    look.reason = "--window";
  } else if (options.preset == TfPreset::kAuto && options.tf_path.empty() &&
             volume.suggested_window &&
             (*volume.suggested_window)[0] < (*volume.suggested_window)[1]) {
    look.window_low = (*volume.suggested_window)[0];
    look.window_high = (*volume.suggested_window)[1];
    look.reason = "the file's window";
  } else if (look.preset == TfPreset::kCtSoftTissue) {
    look.window_low = -100, look.window_high = 300, look.reason = "Hounsfield soft tissue";
  } else if (look.preset == TfPreset::kCtBone) {
    look.window_low = 200, look.window_high = 2000, look.reason = "Hounsfield bone";
  } else if (look.preset == TfPreset::kMriHead) {
    look.window_low = volume.window_low, look.window_high = volume.window_high;
    look.reason = "whole range";
  } else {
    const HistogramWindow h = AnalyseHistogram(volume);
    look.window_low = data(h.low);
    look.window_high = data(h.high);
    char text[160];
    std::snprintf(text, sizeof text,
                  "histogram: background <= %.1f, 1st..99.5th percentile of the other %.0f%%",
                  data(h.background_max), 100 * h.foreground_fraction);
    look.reason = text;
  }
  // The window in the texture's normalised units, clipped to 0..1.
  const double lo = std::clamp(Normalise(volume, look.window_low), 0.0, 1.0 - 1.0 / 255);
  const double hi = std::clamp(Normalise(volume, look.window_high), lo + 1.0 / 255, 1.0);
  if (!options.tf_path.empty()) {
    // A table of control points: 1 MiB is some 30,000 lines, far more than
    // any table needs; a larger file (or /dev/zero) is a mistake, refused.
    constexpr size_t kMaxTfFileBytes = size_t{1} << 20;
    Result<std::string> text = ReadFile(options.tf_path, kMaxTfFileBytes);
    if (!text.ok()) {
      if (text.status().code() == StatusCode::kNotFound)
        return NotFound(options.tf_path + ": cannot open the transfer function file");
      return text.status();
    }
    CVBAR_ASSIGN_OR_RETURN(look.tf, ParseTransferFunctionText(*text, options.tf_path, volume,
                                                              look.window_low, look.window_high));
    look.reason += ", table " + options.tf_path;
    return look;
  }
  switch (look.preset) {
    case TfPreset::kMriHead: {
      // Today's table, stretched onto the window.
      TransferFunction head = MriHeadPoints(lo, hi);
      look.tf = head;
      break;
    }
    case TfPreset::kCtSoftTissue:
      look.tf = TransferFunction::Ramp(lo, hi, 0.08f);
      break;
    case TfPreset::kCtBone:
      look.tf = TransferFunction::Ramp(lo, hi, 0.4f);
      break;
    default:
      look.tf = TransferFunction::Ramp(lo, hi, 0.25f);
      break;
  }
  // Preset opacities are per millimetre: per voxel of this volume's size.
  const double voxel_mm = 1e3 * volume.spacing_m.minCoeff();
  if (voxel_mm > 0 && std::isfinite(voxel_mm)) look.tf = look.tf.ForStep(voxel_mm);
  return look;
}

}  // namespace cvbar
