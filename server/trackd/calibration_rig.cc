// The camera rig a daemon config names (calibration:, LoadCalibrationRig):
// a cvbar rig file, or an OpenCV stereo file placed by
// calibration_canvas_from_camera1.
#include "server/trackd/config.h"

namespace cvbar {

Result<Rig> LoadCalibrationRig(const DaemonConfig& c) {
  if (!IsOpenCvFileStorage(c.calibration)) {
    if (c.calibration_canvas_from_camera1)
      return InvalidArgument(c.path +
                             ": calibration_canvas_from_camera1: only for an OpenCV stereo file, "
                             "but " +
                             c.calibration + " is a rig file");
    return LoadRig(c.calibration);
  }
  Result<OpenCvStereoFile> stereo = LoadOpenCvStereo(c.calibration);
  if (!stereo.ok()) return stereo.status();
  StereoRigOptions o;
  if (c.source.cameras.size() == 2 && !c.source.cameras[0].name.empty() &&
      !c.source.cameras[1].name.empty())
    o.names = {c.source.cameras[0].name, c.source.cameras[1].name};
  if (c.calibration_canvas_from_camera1) o.world_from_camera1 = *c.calibration_canvas_from_camera1;
  Result<Rig> rig = RigFromStereoFile(*stereo, o);
  if (!rig.ok()) return Status(rig.status().code(), c.calibration + ": " + rig.status().message());
  return rig;
}

}  // namespace cvbar
