// TransferFunction: maps a normalised voxel value (0..1 of the Volume's data
// range: its u8 / 255, or voxels16 / 65535) to emitted colour and opacity.
//
// 256 entries, one per u8 voxel value (the shader takes the nearest entry of
// the trilinearly filtered value); colours are straight (not
// premultiplied) RGB in 0..1, and alpha is the opacity of one reference step
// of one voxel. ForStep() converts alpha to a different ray step (opacity
// correction a' = 1 - (1 - a)^step), done once on the CPU so the shader only
// composites. Built from piecewise-linear control points:
//
//   TransferFunction tf = TransferFunction::FromPoints({
//       {0.10, {0, 0, 0, 0}}, {0.30, {1, 0.8, 0.7, 0.02}}, {1.0, {1, 1, 1, 0.2}}});
//
// Looks (ChooseLook): a preset, a window and the resulting table for one
// volume. Presets are ramps over a window [lo, hi] of data values (the
// volume's native units: Hounsfield for CT); values below lo are clear.
//   mri-head     today's Colin27 1 mm table (whole data range)
//   mri-brain    a warm ramp; its window comes from the histogram
//   ct-soft-tissue, ct-bone   Hounsfield windows [-100, 300], [200, 2000]
//   auto         CT when the value range looks like Hounsfield (min <= -500,
//                max >= 300), else MRI: mri-brain with the histogram window
// A volume with Volume::suggested_window (a DICOM file's Window Center/Width)
// and no --preset, --tf or --window gets that window (reason "the file's
// window"), the table still auto's (ct-bone or mri-brain).
// The histogram window: background is the dominant low mode of the 8-bit
// histogram up to its first valley; the window spans the 1st..99.5th
// percentile of the remaining voxels. Preset opacities are per millimetre
// and converted to the volume's voxel size, so 0.5 mm and 1 mm look alike.
//
// --tf FILE, a text file; '#' starts a comment, blank lines are skipped:
//   units normalised        # or: units data (default normalised)
//   # value  r    g    b    a     (colour 0..1, a = opacity per voxel step)
//   0.20     0    0    0    0
//   0.50     0.9  0.5  0.4  0.02
//   1.00     1    0.9  0.8  0.1
// Values ascend. "normalised" values are 0..1 of the window (--window, else
// the volume's whole range); "data" values are native units. Bad lines:
//   "x.tf:3: expected 'value r g b a', got 2 fields"
#pragma once

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "client/volume/volume.h"
#include "server/base/status.h"

namespace cvbar {

class TransferFunction {
 public:
  static constexpr int kEntries = 256;
  struct Point {
    double value;          // normalised voxel value 0..1
    Eigen::Vector4f rgba;  // straight colour, alpha per voxel step
  };

  // All zero (fully transparent).
  TransferFunction();
  // Control points sorted by value; before the first and after the last the
  // end points hold. Bug (check) if empty or unsorted.
  static TransferFunction FromPoints(const std::vector<Point>& points);
  // For T1-weighted MRI heads such as Colin27 normalised by min/max: air and
  // noise transparent, skin and soft tissue faint, grey matter pink, white
  // matter brighter and denser.
  static TransferFunction MriHead();

  // A ramp over normalised [lo, hi] (0 <= lo < hi <= 1): clear below lo,
  // dark red through orange to pale beige, opacity rising to `max_alpha`.
  static TransferFunction Ramp(double lo, double hi, float max_alpha);

  const std::array<Eigen::Vector4f, kEntries>& entries() const { return entries_; }
  // Alpha corrected for a ray step of `step_voxels` (> 0) voxels.
  TransferFunction ForStep(double step_voxels) const;
  // Largest alpha over the entries [lo, hi] (u8 values, lo <= hi).
  float MaxAlpha(int lo, int hi) const;

 private:
  std::array<Eigen::Vector4f, kEntries> entries_;
};

enum class TfPreset { kAuto, kMriHead, kMriBrain, kCtSoftTissue, kCtBone };
// "auto", "mri-head", "mri-brain", "ct-soft-tissue", "ct-bone".
const char* TfPresetName(TfPreset preset);
// kInvalidArgument "'x' is not auto|mri-head|mri-brain|ct-soft-tissue|ct-bone".
Result<TfPreset> ParseTfPreset(const std::string& name);

// What the 8-bit histogram of a volume says (all in normalised 0..1).
struct HistogramWindow {
  double background_max = 0;  // voxels <= this are background
  double low = 0, high = 1;   // 1st and 99.5th percentile of the rest
  double foreground_fraction = 0;
};
HistogramWindow AnalyseHistogram(const Volume& volume);

struct LookOptions {
  TfPreset preset = TfPreset::kAuto;
  std::string tf_path;                          // --tf FILE, overrides the preset's table
  std::optional<std::array<double, 2>> window;  // --window LO,HI, data units
};

struct Look {
  TfPreset preset = TfPreset::kAuto;       // the one used (never kAuto)
  std::string modality;                    // "MRI" or "CT"
  std::string reason;                      // why: "auto: histogram", "--window", ...
  double window_low = 0, window_high = 1;  // data units
  TransferFunction tf;                     // alpha per voxel step
  // "look mri-brain (MRI, auto: histogram), window 62.0..119.0, ..."
  std::string Describe() const;
};

// Picks the preset and window for `volume` (see the header comment) and
// loads --tf. kInvalidArgument for a bad window ("--window: ..."), kNotFound
// or kInvalidArgument naming the file and line for a bad --tf file,
// kResourceExhausted for one over 1 MiB ("FILE: larger than 1048576 bytes").
Result<Look> ChooseLook(const Volume& volume, const LookOptions& options = {});

// Parses the --tf text; `name` prefixes errors. Values come back mapped to
// normalised 0..1 of the volume's range given the window (data units).
Result<TransferFunction> ParseTransferFunctionText(const std::string& text, const std::string& name,
                                                   const Volume& volume, double window_low,
                                                   double window_high);

}  // namespace cvbar
