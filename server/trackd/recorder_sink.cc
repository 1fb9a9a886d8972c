#include "server/trackd/recorder_sink.h"

namespace cvbar {

Status RecorderSink::Push(const FrameSet& frames) {
  if (!writer_) {
    std::vector<std::string> names;
    for (const CameraModel& cam : rig_.cameras) names.push_back(cam.name);
    CVBAR_ASSIGN_OR_RETURN(writer_, RecordingWriter::Create(path_, HeaderFor(frames, names)));
    CVBAR_RETURN_IF_ERROR(SaveRig(rig_, path_ + ".rig.yaml"));
  }
  return writer_->Append(frames);
}

Status RecorderSink::Stop() {
  if (!writer_) return OkStatus();
  Status s = writer_->Close();
  writer_.reset();
  return s;
}

}  // namespace cvbar
