#include "calib/synthetic_export.h"

#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "server/base/file_util.h"
#include "server/sim/synthetic_rig.h"

namespace cvbar {

Status SyntheticExportOptions::Check() const {
  if (out_dir.empty()) return InvalidArgument("--out: missing");
  if (frames < 1 || frames > 100000) return InvalidArgument("--frames: must be in [1, 100000]");
  if (!(fps > 0 && fps <= 1000)) return InvalidArgument("--fps: must be in (0, 1000]");
  return OkStatus();
}

namespace {

// The tracking config for the default head scenario: the markers the rig's
// head prop wears, and the wand.
std::string TrackingYaml(int cameras, double fps) {
  std::string s =
      "# cvbar-trackd config for this exported sequence\n"
      "source:\n"
      "  kind: images\n"
      "  fps: " +
      std::to_string(fps) +
      "\n"
      "  cameras:\n";
  for (int i = 0; i < cameras; ++i)
    s += "    - {name: cam" + std::to_string(i) + ", pattern: frames/cam" + std::to_string(i) +
         "_%04d.png}\n";
  s += "calibration: rig.yaml\n"
       "markers:\n"
       "  - {name: head.red, colour: red}\n"
       "  - {name: head.green, colour: green}\n"
       "  - {name: head.blue, colour: blue}\n"
       "  - {name: wand.tip, colour: yellow}\n"
       "objects:\n"
       "  - name: head\n"
       "    kind: head\n"
       "    markers: [head.red, head.green, head.blue]\n"
       "    positions: [[-0.07, 0.05, -0.02], [0.07, 0.05, -0.02], [0.0, 0.09, -0.02]]\n"
       "    filter: {kind: none}\n"
       "  - {name: wand, kind: point, markers: [wand.tip], filter: {kind: none}}\n";
  return s;
}

Status WriteImage(const std::string& path, const cv::Mat& image) {
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", image, png)) return Internal(path + ": PNG encoding failed");
  } catch (const cv::Exception& e) {
    return Internal(path + ": " + e.what());
  }
  return WriteFileAtomic(path,
                         std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

}  // namespace

Status ExportSyntheticSequence(const SyntheticExportOptions& o) {
  CVBAR_RETURN_IF_ERROR(o.Check());
  SyntheticRigOptions rig_options;
  const Rig cameras = MakeSyntheticCameras(rig_options);
  CVBAR_ASSIGN_OR_RETURN(SyntheticScene scene, SceneByName(o.scenario, cameras));
  CVBAR_ASSIGN_OR_RETURN(SyntheticRig rig, SyntheticRig::Create(rig_options, std::move(scene)));

  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(o.out_dir) / "frames", ec);
  if (ec) return Unavailable(o.out_dir + ": cannot create: " + ec.message());
  CVBAR_RETURN_IF_ERROR(SaveRig(rig.rig(), o.out_dir + "/rig.yaml"));
  CVBAR_RETURN_IF_ERROR(
      WriteFileAtomic(o.out_dir + "/tracking.yaml", TrackingYaml(rig.camera_count(), o.fps)));

  std::string truth;
  for (int k = 0; k < o.frames; ++k) {
    const double t = k / o.fps;
    const std::vector<cv::Mat> views = rig.Render(t, static_cast<uint64_t>(k));
    for (size_t c = 0; c < views.size(); ++c) {
      char name[64];
      std::snprintf(name, sizeof name, "/frames/cam%zu_%04d.png", c, k);
      CVBAR_RETURN_IF_ERROR(WriteImage(o.out_dir + name, views[c]));
    }
    const GroundTruth gt = rig.Truth(t);
    char line[256];
    std::snprintf(line, sizeof line, "{\"seq\":%d,\"t_s\":%.9f,\"markers\":{", k, t);
    truth += line;
    for (size_t m = 0; m < gt.markers.size(); ++m) {
      const Eigen::Vector3d& p = gt.markers[m].centre_in_world;
      std::snprintf(line, sizeof line, "%s\"%s\":[%.6f,%.6f,%.6f]", m ? "," : "",
                    gt.markers[m].name.c_str(), p.x(), p.y(), p.z());
      truth += line;
    }
    truth += "}";
    if (gt.has_head) {
      const Eigen::Vector3d h = gt.world_from_head.translation;
      std::snprintf(line, sizeof line, ",\"head\":[%.6f,%.6f,%.6f]", h.x(), h.y(), h.z());
      truth += line;
    }
    truth += "}\n";
    if (o.frames >= 10 && (k + 1) % (o.frames / 10) == 0)
      std::fprintf(stderr, "cvbar-calib: %d/%d frames\n", k + 1, o.frames);
  }
  return WriteFileAtomic(o.out_dir + "/truth.jsonl", truth);
}

}  // namespace cvbar
