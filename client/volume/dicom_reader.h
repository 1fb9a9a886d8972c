// DICOM volumes through GDCM: the image series of a folder (scanned
// recursively), of a DICOMDIR (its folder is scanned), or one multi-frame
// file, listed and loaded into a Volume in Hounsfield units (CT) or the
// file's own rescaled values. No GDCM type appears here: cvbar_volume links
// GDCM privately.
//
// Slices: the files of one Series Instance UID, each one frame (or one
// file of several frames, geometry from GDCM's reading of it), sorted by
// their position along the slice normal n = row x column direction
// (Image Position (Patient) . n), never by file name or instance number.
// Irregular series are refused, not resampled, with one line naming the
// slice: different Rows/Columns, Image Orientation or Pixel Spacing than the
// first slice; two slices at one position; a missing slice (a step >= 1.5x
// the median step); uneven spacing (a step off the median by more than
// slice_spacing_tolerance); gantry tilt (a step off the slice normal by more
// than tilt_tolerance_rad). A series of one slice is refused too.
//
// Values: each slice's Rescale Slope/Intercept applied (CT: Hounsfield
// units); signed or unsigned 8/16/32-bit pixels; kept 16 bits (voxels16,
// like NIfTI i16) over the data's window. The first Window Center/Width of
// the first slice becomes Volume::suggested_window (data units).
//
// Frames: DICOM's patient frame is LPS (x to the patient's left, y
// posterior, z superior); ras_from_index = diag(-1, -1, 1) * [row col n]
// (unit columns), so the renderer treats it exactly like NIfTI's RAS and a
// patient's left lands where the NIfTI path puts it. Index i runs along a
// row (Columns of them), j down the columns (Rows), k along n; spacing_m is
// {Pixel Spacing[1], Pixel Spacing[0], the slice step} in metres.
//
//   Result<Volume> v = LoadDicom("/data/ct", {.series = "1"});
//   // v->dims == {512, 512, 300}, v->source_type == VoxelType::kI16
//
// Sizes are checked before anything is allocated (Rows, Columns, slices
// against the 3D image limit; each file's pixel bytes against its Pixel
// Data element and its size on disk). Errors are one line naming the file:
//   "ct/0007.dcm: Pixel Data holds 1000 bytes, Rows 512 x Columns 512 x 1
//    frame x 16 bits need 524288"
#pragma once

#include <Eigen/Core>
#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "client/volume/volume.h"
#include "server/base/status.h"

namespace cvbar {

// One image series as --list-series prints it.
struct DicomSeriesInfo {
  std::string uid;          // Series Instance UID
  std::string patient;      // Patient's Name, as stored ("Doe^John")
  std::string study;        // Study Description
  std::string description;  // Series Description
  std::string modality;     // "CT", "MR", ...
  // Columns x Rows x slices (slices: files, or the frames of one file).
  std::array<int, 3> size = {0, 0, 0};
  // Pixel Spacing (column, row) and the median slice step, metres; 0 where
  // the files do not say (an enhanced multi-frame file keeps it in its
  // functional groups, read on load).
  Eigen::Vector3d spacing_m = Eigen::Vector3d::Zero();
  int files = 0;
};

struct DicomLoadOptions {
  // Which series: its UID, or its index in ListDicomSeries' order. Empty:
  // the only series (several -> kInvalidArgument listing them).
  std::string series;
  VolumeLoadOptions volume;
  // A step may differ from the median step by this fraction of it (plus
  // 0.01 mm for rounding in the files) before the series counts as uneven.
  double slice_spacing_tolerance = 0.02;
  // Largest angle between a step and the slice normal (gantry tilt).
  double tilt_tolerance_rad = 0.002;
  // Checks the volume options, tolerances in [0, 0.5] and [0, 0.5].
  Status Check() const;
};

// The image series under `path` (a folder, a DICOMDIR, or one file),
// sorted by UID. kNotFound (no such path), kInvalidArgument (no DICOM image
// series there: "DIR: no DICOM image series (12 files, none an image)").
Result<std::vector<DicomSeriesInfo>> ListDicomSeries(const std::string& path);

// One line for a listing: "0  1.2.3...  CT  512x512x300  0.70x0.70x1.25 mm
// 300 files  patient 'Doe^John'  study 'Head'  series 'Bone'".
std::string DicomSeriesLine(int index, const DicomSeriesInfo& info);

// The selected series as a Volume (see the header comment). kInvalidArgument
// (several series and none chosen, an unknown series, an irregular or
// one-slice series, a size over the limit), kUnimplemented (colour or
// floating-point pixels, several multi-frame files), kDataLoss (a file
// holding fewer pixel bytes than it claims, a frame GDCM cannot decode),
// kResourceExhausted (out of memory).
Result<Volume> LoadDicom(const std::string& path, const DicomLoadOptions& options = {});

// A DICOM series opened for reading one slice at a time, so a series larger
// than memory can be bricked (cvbar-brick: MakeDicomSource in
// client/brick/slice_source.h). Open does what LoadDicom does before it
// decodes (scan, selection, slice order and every geometry and size check,
// with LoadDicom's errors); ReadSlice decodes one file with GDCM. Slice k's
// values are LoadDicom's before windowing: windowing them over the min/max
// of all slices (ApplyWindow) gives LoadDicom's voxels16 exactly.
//
//   auto r = DicomSliceReader::Open("/data/ct");
//   std::vector<float> hu(r.value()->dims()[0] * r.value()->dims()[1]);
//   Status st = r.value()->ReadSlice(0, hu.data());
class DicomSliceReader {
 public:
  static Result<std::unique_ptr<DicomSliceReader>> Open(const std::string& path,
                                                        const DicomLoadOptions& options = {});
  ~DicomSliceReader();
  DicomSliceReader(const DicomSliceReader&) = delete;
  DicomSliceReader& operator=(const DicomSliceReader&) = delete;
  // LoadDicom's Volume fields: dims, spacing_m, ras_from_index (RAS, as the
  // header comment), suggested_window (the first slice's Window Center/Width).
  const std::array<int, 3>& dims() const { return dims_; }
  const Eigen::Vector3d& spacing_m() const { return spacing_m_; }
  const Eigen::Matrix3d& ras_from_index() const { return ras_from_index_; }
  const std::optional<std::array<double, 2>>& suggested_window() const { return suggested_window_; }
  const std::string& series_uid() const { return series_uid_; }
  // LoadDicom's source_type, from the slices read so far (rescaled or signed
  // ones make it i16): exact once every slice has been read.
  VoxelType source_type() const;
  // Slice k (0 <= k < dims()[2]) into out (dims()[0] * dims()[1] floats,
  // rescaled: Hounsfield units for CT). One multi-frame file is decoded
  // whole on the first read and kept. kDataLoss (a frame GDCM cannot
  // decode, a file changed since Open), kUnimplemented (colour, float
  // pixels), naming the file.
  Status ReadSlice(int k, float* out);

 private:
  struct Impl;  // the checked slice files (GDCM stays in dicom_reader.cc)
  explicit DicomSliceReader(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
  std::array<int, 3> dims_ = {0, 0, 0};
  Eigen::Vector3d spacing_m_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d ras_from_index_ = Eigen::Matrix3d::Identity();
  std::optional<std::array<double, 2>> suggested_window_;
  std::string series_uid_;
};

// True when LoadVolume hands `path` to LoadDicom: a folder, a file named
// DICOMDIR, or a file with the DICOM preamble ("DICM" at bytes 128..131).
bool IsDicomPath(const std::string& path);

}  // namespace cvbar
