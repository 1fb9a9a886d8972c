// Exports the synthetic rig as an image-sequence data set: what a real
// two-camera capture with a calibration would look like, with ground truth.
//
//   DIR/rig.yaml                 the exact calibration (LoadRig format)
//   DIR/frames/cam<i>_%04d.png   one image per camera per frame (lossless)
//   DIR/tracking.yaml            a cvbar-trackd config reading them
//   DIR/truth.jsonl              per frame: seq, time, every marker centre and
//                                the head position in the world, metres
//
// Every file is written atomically; progress is printed every 10 %.
#pragma once

#include <string>

#include "server/base/status.h"

namespace cvbar {

struct SyntheticExportOptions {
  std::string out_dir;
  std::string scenario = "default";
  int frames = 60;
  double fps = 30.0;
  Status Check() const;
};

Status ExportSyntheticSequence(const SyntheticExportOptions& options);

}  // namespace cvbar
