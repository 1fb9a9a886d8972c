// NRRD files written by hand for the reader tests (tests/volume, tests/brick):
// a text header from its fields, attached raw or gzip data, a detached data
// file, and the header fields that describe a Volume's orientation.
#pragma once

#include <Eigen/Core>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include "client/volume/volume.h"
#include "tests/volume/volume_files.h"

namespace cvbar::volumetest {

inline std::string ReadBytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// Every byte a gzip file inflates to.
inline std::vector<uint8_t> GunzipAll(const std::string& path) {
  std::vector<uint8_t> out;
  gzFile f = gzopen(path.c_str(), "rb");
  if (f == nullptr) return out;
  uint8_t buf[1 << 16];
  for (int n; (n = gzread(f, buf, sizeof buf)) > 0;) out.insert(out.end(), buf, buf + n);
  gzclose(f);
  return out;
}

// `header` (fields, one a line, without the magic and the blank line) with
// the data attached after it, gzip-compressed when `gzip`.
inline void WriteNrrd(const std::string& path, const std::string& header,
                      const std::vector<uint8_t>& data, bool gzip = false) {
  std::string bytes(data.begin(), data.end());
  if (gzip) {
    WriteGz(path + ".gz.tmp", data);
    bytes = ReadBytes(path + ".gz.tmp");
  }
  std::ofstream(path, std::ios::binary) << "NRRD0004\n# written by the test\n"
                                        << header << "\n"
                                        << bytes;
}

// A detached header (no blank line, nothing after it).
inline void WriteNhdr(const std::string& path, const std::string& header) {
  std::ofstream(path, std::ios::binary) << "NRRD0005\n" << header;
}

// "(x,y,z)" with every digit a double needs.
inline std::string Vec(const Eigen::Vector3d& v) {
  std::ostringstream s;
  s.precision(17);
  s << "(" << v.x() << "," << v.y() << "," << v.z() << ")";
  return s.str();
}

// "space: ...\nspace directions: ...\n" for a volume's RAS orientation and
// spacing, written in LPS (x, y negated) or RAS.
inline std::string SpaceFields(const Eigen::Matrix3d& ras_from_index, const Eigen::Vector3d& mm,
                               bool lps) {
  Eigen::Matrix3d m = ras_from_index * mm.asDiagonal();
  if (lps) m.topRows(2) *= -1;
  return std::string("space: ") + (lps ? "left-posterior-superior" : "right-anterior-superior") +
         "\nspace directions: " + Vec(m.col(0)) + " " + Vec(m.col(1)) + " " + Vec(m.col(2)) +
         "\nspace origin: (1.5,-2,3)\n";
}

}  // namespace cvbar::volumetest
