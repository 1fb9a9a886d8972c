// The DICOM scan shared by ListDicomSeries and LoadDicom (dicom_series.cc,
// dicom_reader.cc): each file's header tags as GDCM's Scanner reads them
// (no pixel data), grouped by Series Instance UID. Internal to cvbar_volume
// (surface cvbar_volume_file); no GDCM type appears here.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <string>
#include <vector>

#include "client/volume/dicom_reader.h"
#include "server/base/status.h"

namespace cvbar {
namespace volume_internal {

// One file's header, from the scanner's strings ("" / false when absent).
struct DicomFileTags {
  std::string path;
  int rows = 0, columns = 0, frames = 1, bits_allocated = 0, samples_per_pixel = 1;
  bool has_position = false, has_orientation = false, has_pixel_spacing = false;
  Eigen::Vector3d position_mm = Eigen::Vector3d::Zero();       // Image Position (Patient)
  Eigen::Vector3d row_dir = Eigen::Vector3d::UnitX();          // Image Orientation: along a row
  Eigen::Vector3d col_dir = Eigen::Vector3d::UnitY();          //   ... down a column
  Eigen::Vector2d pixel_spacing_mm = Eigen::Vector2d::Ones();  // (between rows, between columns)
  std::string patient, study, description, modality;
  bool has_window = false;
  double window_center = 0, window_width = 0;
};

struct DicomSeries {
  std::string uid;
  std::vector<DicomFileTags> files;  // in scan order (file name), not sorted
};

// Every image file (one with Rows, Columns and Pixel Data) under `path`
// (a folder, recursively; a DICOMDIR's folder; or one file), grouped by
// series, series sorted by UID. Errors as ListDicomSeries.
Result<std::vector<DicomSeries>> ScanDicom(const std::string& path);

// The series `which` names (UID or index); empty: the only one.
Result<const DicomSeries*> SelectDicomSeries(const std::vector<DicomSeries>& series,
                                             const std::string& which, const std::string& path);

// The slice geometry of a series of single-frame files: the files in order
// along the slice normal and the median step.
struct SliceOrder {
  std::vector<const DicomFileTags*> slices;  // into the series' files
  double step_mm = 1;
};

// Sorts the series along the slice normal and checks its geometry (the
// header comment of dicom_reader.h: one frame per file, position and
// orientation present, one size, orientation and pixel spacing, at least 2
// slices, no duplicate or missing slice, even spacing, no gantry tilt);
// kInvalidArgument / kUnimplemented naming the slice.
Result<SliceOrder> SortSlices(const DicomSeries& series, const DicomLoadOptions& options);

// Its listing line's facts (the slice step: median of the sorted steps).
DicomSeriesInfo DicomInfoOf(const DicomSeries& series);

// The slice normal row x col of a file (unit).
inline Eigen::Vector3d SliceNormal(const DicomFileTags& f) {
  return f.row_dir.cross(f.col_dir).normalized();
}

}  // namespace volume_internal
}  // namespace cvbar
