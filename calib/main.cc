// cvbar-calib: offline calibration tools.
//
//   cvbar-calib synthetic --out DIR [--scenario NAME] [--frames N] [--fps F]
//       exports the synthetic rig as an image sequence with its exact
//       calibration, a tracking config and ground truth.
//   cvbar-calib check-rig FILE
//       loads a rig file and prints each camera's centre and baseline.
#include <cstdio>
#include <cstring>
#include <string>

#include "calib/synthetic_export.h"
#include "server/vision/camera.h"

namespace {

void Usage(FILE* f) {
  std::fprintf(f,
               "usage: cvbar-calib synthetic --out DIR [--scenario NAME] [--frames N] [--fps F]\n"
               "       cvbar-calib check-rig FILE\n"
               "  synthetic   export the synthetic rig as image sequences + rig.yaml +\n"
               "              tracking.yaml + truth.jsonl (default scenario 'default',\n"
               "              60 frames at 30 fps)\n"
               "  check-rig   validate a rig calibration file and print its cameras\n");
}

int Fail(const std::string& msg) {
  std::fprintf(stderr, "cvbar-calib: %s\n", msg.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    Usage(argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  if (cmd == "synthetic") {
    cvbar::SyntheticExportOptions o;
    for (int i = 2; i < argc; ++i) {
      const std::string a = argv[i];
      if (i + 1 >= argc) return Fail(a + ": missing value");
      const std::string v = argv[++i];
      try {
        if (a == "--out")
          o.out_dir = v;
        else if (a == "--scenario")
          o.scenario = v;
        else if (a == "--frames")
          o.frames = std::stoi(v);
        else if (a == "--fps")
          o.fps = std::stod(v);
        else
          return Fail("unknown option " + a);
      } catch (const std::exception&) {
        return Fail(a + ": not a number: " + v);
      }
    }
    cvbar::Status s = cvbar::ExportSyntheticSequence(o);
    if (!s.ok()) return Fail(s.message());
    std::printf("cvbar-calib: wrote %d frames to %s\n", o.frames, o.out_dir.c_str());
    return 0;
  }
  if (cmd == "check-rig") {
    if (argc != 3) return Fail("check-rig: expected one FILE");
    cvbar::Result<cvbar::Rig> rig = cvbar::LoadRig(argv[2]);
    if (!rig.ok()) return Fail(rig.status().message());
    for (size_t i = 0; i < rig->cameras.size(); ++i) {
      const auto& c = rig->cameras[i];
      const Eigen::Vector3d p = c.CentreInWorld();
      std::printf("%s: %dx%d f=%.1f px, centre (%.4f, %.4f, %.4f) m\n", c.name.c_str(), c.width,
                  c.height, c.K(0, 0), p.x(), p.y(), p.z());
    }
    if (rig->cameras.size() >= 2) {
      std::printf("baseline %s-%s: %.4f m\n", rig->cameras[0].name.c_str(),
                  rig->cameras[1].name.c_str(),
                  (rig->cameras[0].CentreInWorld() - rig->cameras[1].CentreInWorld()).norm());
    }
    return 0;
  }
  Usage(stderr);
  return Fail("unknown command '" + cmd + "'");
}
