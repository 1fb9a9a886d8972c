// RecorderSink: records the raw frame sets losslessly (--record FILE; see
// server/sources/recording.h for the format) with the rig's calibration
// beside it as FILE.rig.yaml. The file is created at the first frame set,
// whose image sizes fix the recording's header. A FrameSetSink; a failed
// write ends the run (a recording with holes is worse than none).
#pragma once

#include <memory>
#include <string>

#include "server/sources/recording.h"
#include "server/trackd/sink.h"
#include "server/vision/camera.h"

namespace cvbar {

class RecorderSink final : public FrameSetSink {
 public:
  RecorderSink(std::string path, Rig rig) : path_(std::move(path)), rig_(std::move(rig)) {}
  Status Push(const FrameSet& frames) override;
  Status Stop() override;  // closes the recording: the index and the last CRC land

 private:
  std::string path_;
  Rig rig_;
  std::unique_ptr<RecordingWriter> writer_;
};

}  // namespace cvbar
