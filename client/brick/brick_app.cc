#include "client/brick/brick_app.h"

#include <sys/resource.h>

#include <cmath>
#include <cstdio>
#include <iostream>
#include <new>

#include "client/brick/brick_writer.h"
#include "client/volume/volume.h"
#include "server/base/cli.h"
#include "server/base/log.h"

namespace cvbar {

namespace {

// The volume to brick; nullptr after printing the error.
std::unique_ptr<SliceSource> OpenSource(const std::string& in, int procedural, bool have_raw,
                                        RawVolumeSpec* raw, const DicomLoadOptions& dicom) {
  if (procedural > 0) return MakeProceduralSource(procedural);
  if (have_raw) {
    raw->path = in;
    Result<std::unique_ptr<SliceSource>> r = MakeRawSource(*raw);
    if (!r.ok()) {
      std::cerr << "cvbar-brick: " << r.status().message() << "\n";
      return nullptr;
    }
    return std::move(r).value();
  }
  if (in.ends_with(".nrrd") || in.ends_with(".nhdr")) {
    Result<std::unique_ptr<SliceSource>> r = MakeNrrdSource(in);  // raw NRRD streams
    if (!r.ok()) {
      std::cerr << "cvbar-brick: " << r.status().message() << "\n";
      return nullptr;
    }
    return std::move(r).value();
  }
  if (IsDicomPath(in)) {  // a folder, a DICOMDIR or a DICM file: decoded file by file
    Result<std::unique_ptr<SliceSource>> r = MakeDicomSource(in, dicom);
    if (!r.ok()) {
      std::cerr << "cvbar-brick: " << r.status().message() << "\n";
      return nullptr;
    }
    return std::move(r).value();
  }
  Result<Volume> v = LoadVolume(in);
  if (!v.ok()) {
    std::cerr << "cvbar-brick: " << v.status().message() << "\n";
    return nullptr;
  }
  return MakeVolumeSource(std::move(v).value());
}

}  // namespace

int BrickAppMain(int argc, char** argv) {
  InitLogFromEnv();
  BrickWriterOptions o;
  o.progress = true;
  std::string in, out;
  int procedural = 0;
  bool quiet = false, have_raw = false;
  RawVolumeSpec raw;
  DicomLoadOptions dicom;
  cli::CommandLine cl(
      "cvbar-brick",
      "Cuts a volume into a brick store: power-of-2 bricks with shared borders,\n"
      "a resolution pyramid, black/white classification, per-brick codec and CRC.\n"
      "IN is a NIfTI .nii/.nii.gz, a NRRD .nrrd/.nhdr, a DICOM series (a folder, a DICOMDIR\n"
      "or one file; streamed file by file), a raw file (--raw-dims), or - with --procedural.");
  cl.options()
      .Arg("IN", &in)
      .Arg("OUT.cvbs", &out)
      .Value("brick", &o.brick_edge, "N", "brick edge, a power of 2 (default 64)")
      .Value("codec", "C", "lz4|zstd|png|none (default lz4)",
             [&o](const std::string& text) {
               CVBAR_ASSIGN_OR_RETURN(o.codec, ParseBrickCodec(text));
               return OkStatus();
             })
      .Value("zstd-level", &o.zstd_level, "L", "zstd level 1..19 (default 3)")
      .Value("black", &o.black, "F", "black below this mean, fraction of full scale (default 0.01)")
      .Value("white", &o.white, "F", "white above this mean, fraction of full scale (default 0.99)")
      .Value("procedural", "SIZE", "the procedural SIZE^3 u8 volume instead of IN (IN is -)",
             [&procedural](const std::string& text) {
               CVBAR_RETURN_IF_ERROR(cli::ParseValue(text, &procedural));
               return procedural >= 1 && procedural <= (1 << 16)
                          ? OkStatus()
                          : InvalidArgument("must be in [1, 65536]");
             })
      .Value("raw-dims", "X,Y,Z", "read IN as raw voxels of these dims (streamed by slices)",
             [&raw, &have_raw](const std::string& text) {
               Eigen::Vector3d d;
               CVBAR_RETURN_IF_ERROR(cli::ParseValue(text, &d));
               for (int a = 0; a < 3; ++a) {
                 if (d[a] != std::floor(d[a]) || d[a] < 1 || d[a] > (1 << 20))
                   return InvalidArgument("'" + text + "' is not X,Y,Z voxel counts");
                 raw.dims[a] = static_cast<int>(d[a]);
               }
               have_raw = true;
               return OkStatus();
             })
      .Value("raw-type", "T", "raw voxel type u8|u16 (default u8)",
             [&raw](const std::string& text) {
               CVBAR_ASSIGN_OR_RETURN(raw.type, ParseVoxelType(text));
               return OkStatus();
             })
      .Value("raw-spacing-mm", "X,Y,Z", "raw voxel size in mm (default 1,1,1)",
             [&raw](const std::string& text) {
               Eigen::Vector3d mm;
               CVBAR_RETURN_IF_ERROR(cli::ParseValue(text, &mm));
               raw.spacing_m = mm * 1e-3;
               return OkStatus();
             })
      .Value("raw-header-bytes", &raw.header_bytes, "B", "bytes before the first voxel (default 0)")
      .Flag("raw-big-endian", &raw.big_endian, "raw voxels are big-endian")
      .Value("series", &dicom.series, "UID|INDEX",
             "the DICOM series to brick when IN holds several (UID, or index by UID order)")
      .Flag("quiet", &quiet, "no progress bar");
  if (std::optional<int> exit = cl.ParseOrExit(argc, argv)) return *exit;
  if (Status s = o.Check(); !s.ok()) return cl.UsageError(s);
  if ((procedural > 0) != (in == "-")) {
    return cl.UsageError(InvalidArgument("IN is - exactly when --procedural is given"));
  }
  o.progress = !quiet;
  // Ctrl-C or a kill leaves no multi-GB temporary behind.
  if (Status s = InstallBrickSignalCleanup("cvbar-brick: "); !s.ok()) {
    std::cerr << "cvbar-brick: " << s.message() << "\n";
    return 1;
  }

  std::unique_ptr<SliceSource> source;
  // Loading a volume too large for memory: one line, not std::terminate (the
  // writer turns its own failed allocations into a status).
  try {
    source = OpenSource(in, procedural, have_raw, &raw, dicom);
  } catch (const std::bad_alloc&) {
    std::cerr << "cvbar-brick: " << in << ": out of memory loading the volume\n";
    return 1;
  }
  if (source == nullptr) return 1;
  Result<BrickWriteStats> st = WriteBrickStore(*source, out, o);
  if (!st.ok()) {
    std::cerr << "cvbar-brick: " << st.status().message() << "\n";
    return 1;
  }
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("cvbar-brick: %s: %s (%s, N=%d), peak RSS %.1f MB\n", out.c_str(),
              st->Summary().c_str(), BrickCodecName(o.codec), o.brick_edge, ru.ru_maxrss / 1e3);
  return 0;
}

}  // namespace cvbar
