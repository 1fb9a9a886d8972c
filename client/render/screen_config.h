// Screens and projectors: which images cvbar-render produces and how each
// reaches its projector (the seed's Screen / Viewport3D / Canvas model).
//
// A canvas file (`cvbar-calib canvas`, calib/canvas_file.h) describes the
// canvas' usable rectangle and, per projector, where each projector pixel
// lands on it. A screen config lists the outputs: each is one Viewport3D,
// i.e. one eye's off-axis view through that rectangle, warped into one
// projector's pixels, placed at an offset in a logical screen (the desktop
// spanning every projector, for a display process). Every output renders
// the whole usable rectangle at --width x --height (the DVR image) and is
// then warped to its projector's size.
//
// File (YAML), e.g. render.yaml:
//   canvas: canvas.yml          # the canvas file; relative to this file
//   outputs:                    # at least one, at most 16
//     - projector: 0            # index in the canvas file's projectors
//       eye: left               # left | right
//       offset: [0, 0]          # px, top-left in the logical screen (default [0, 0])
//       size: [1024, 768]       # optional: must equal the projector's size in the canvas file
//       screen: HDMI-1          # --sink display: the X RandR output (Wayland output,
//                               # VK_KHR_display display) it covers; default: a window at offset
//       present: fifo           # --sink display: fifo | mailbox | immediate (default
//       --present-mode)
//     - projector: 1
//       eye: right
//       offset: [1024, 0]
// (projector, eye) pairs are unique: they name the output files
// (frame_NNNN_p<P>_<eye>.png).
//
// Without a config, `--canvas canvas.yml` alone uses DefaultScreenConfig():
// two projectors are passive stereo (projector 0 shows the left eye,
// projector 1 the right, both covering the same canvas through polarising
// filters); any other count gives every projector both eyes as two outputs
// (active stereo: the display process alternates them). Offsets place the
// projectors side by side, left to right, in index order.
//
//   Result<ScreenConfig> c = LoadScreenConfig("render.yaml");
//   Result<Screens> s = LoadScreens(*c);  // reads the canvas file, builds the maps
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "calib/canvas_file.h"
#include "client/display/swapchain.h"
#include "client/render/warp_stage.h"
#include "client/view/viewport.h"
#include "server/base/status.h"

namespace cvbar {

struct ScreenOutput {
  int projector = 0;
  Eye eye = Eye::kLeft;  // kLeft or kRight
  int offset_x_px = 0, offset_y_px = 0;
  int width_px = 0, height_px = 0;  // 0: the canvas file's; else must match it
  // --sink display: the named screen it covers ("" = a window at the offset),
  // and its present mode (unset: --present-mode).
  std::string screen;
  std::optional<PresentMode> present;
};

struct ScreenConfig {
  std::string source;  // the config file ("" for the default), prefixes messages
  std::string canvas_path;
  std::vector<ScreenOutput> outputs;
  // kInvalidArgument naming the field ("outputs[1].eye: ..."): a canvas
  // path, 1..16 outputs, projector >= 0, eye left|right, offsets in
  // [0, 65536), sizes 0 or in [1, 16384], unique (projector, eye).
  Status Check() const;
};

// Reads and checks a screen config; "<path>: <field>: <why>" on a missing
// or unreadable file, bad YAML, or a bad field.
Result<ScreenConfig> LoadScreenConfig(const std::string& path);

// The default described above, for a canvas file of `projectors` projectors
// of the given widths (for the side-by-side offsets).
ScreenConfig DefaultScreenConfig(const std::string& canvas_path, const std::vector<int>& widths_px);

// A config with its canvas file read: the rectangle every output renders and
// one warp map per output.
struct Screens {
  ScreenConfig config;
  CanvasRect rect;
  std::vector<WarpMap> maps;  // maps[i] for config.outputs[i]
};

// Loads config.canvas_path; "outputs[i].projector: 2 is out of range (the
// canvas file has 2 projectors)", "outputs[i].size: 800x600, projector 0 of
// the canvas file is 1024x768", or the canvas file's own one-line error.
Result<Screens> LoadScreens(const ScreenConfig& config);
// Reads the canvas file and applies DefaultScreenConfig().
Result<Screens> LoadDefaultScreens(const std::string& canvas_path);

}  // namespace cvbar
