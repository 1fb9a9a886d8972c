// BoardSpec's checks, text and corners, and the ArUco dictionary table.
#include "server/sim/board_spec.h"

#include <cassert>

namespace cvbar {
namespace {

struct Dictionary {
  const char* name;
  int markers;
};

// OpenCV's predefined dictionaries, in the order of its enum (the
// calibration maps index i to cv::aruco::PREDEFINED_DICTIONARY_NAME(i);
// tests/calib/charuco_test checks the sizes against OpenCV's).
constexpr Dictionary kDictionaries[] = {
    {"4X4_50", 50},           {"4X4_100", 100}, {"4X4_250", 250}, {"4X4_1000", 1000},
    {"5X5_50", 50},           {"5X5_100", 100}, {"5X5_250", 250}, {"5X5_1000", 1000},
    {"6X6_50", 50},           {"6X6_100", 100}, {"6X6_250", 250}, {"6X6_1000", 1000},
    {"7X7_50", 50},           {"7X7_100", 100}, {"7X7_250", 250}, {"7X7_1000", 1000},
    {"ARUCO_ORIGINAL", 1024},
};
constexpr int kDictionaryCount = sizeof kDictionaries / sizeof kDictionaries[0];

std::string Names() {
  std::string out;
  for (const std::string& n : ArucoDictionaryNames()) out += (out.empty() ? "" : ", ") + n;
  return out;
}

// Markers on a ChArUco board: one in every white square.
int MarkerCount(const BoardSpec& b) { return b.cols * b.rows / 2; }

}  // namespace

const std::vector<std::string>& ArucoDictionaryNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const Dictionary& d : kDictionaries) v.emplace_back(d.name);
    return v;
  }();
  return names;
}

int ArucoDictionaryIndex(const std::string& name) {
  for (int i = 0; i < kDictionaryCount; ++i)
    if (name == kDictionaries[i].name) return i;
  return -1;
}

int ArucoDictionaryMarkers(int index) {
  assert(index >= 0 && index < kDictionaryCount);
  return kDictionaries[index].markers;
}

Status BoardSpec::Check() const {
  const int lo = kind == BoardKind::kCharuco ? 3 : 2;
  if (cols < lo || cols > 100 || rows < lo || rows > 100)
    return InvalidArgument(kind == BoardKind::kCharuco
                               ? "--board: ChArUco squares must be in [3, 100] each"
                               : "--board: inner corners must be in [2, 100] each");
  if (!(square_m > 0 && square_m <= 10)) return InvalidArgument("--square: must be in (0, 10] m");
  if (!(margin_squares >= 0 && margin_squares <= 10))
    return InvalidArgument("margin_squares: must be in [0, 10]");
  if (kind == BoardKind::kChessboard) return OkStatus();
  if (!(marker_m > 0 && marker_m < square_m))
    return InvalidArgument("--marker: a ChArUco board needs a marker size in (0, --square) m");
  const int d = ArucoDictionaryIndex(dictionary);
  if (d < 0) return InvalidArgument("--dictionary: '" + dictionary + "' is not one of " + Names());
  if (MarkerCount(*this) > kDictionaries[d].markers)
    return InvalidArgument("--dictionary: a " + Text() + " board needs " +
                           std::to_string(MarkerCount(*this)) + " markers, " + dictionary +
                           " has " + std::to_string(kDictionaries[d].markers));
  if (min_corners < 4) return InvalidArgument("min_corners: must be >= 4");
  return OkStatus();
}

std::string BoardSpec::Text() const {
  return std::string(kind == BoardKind::kCharuco ? "charuco:" : "") + std::to_string(cols) + "x" +
         std::to_string(rows);
}

int BoardSpec::CornerCount() const {
  return kind == BoardKind::kCharuco ? (cols - 1) * (rows - 1) : cols * rows;
}

std::vector<Eigen::Vector3d> BoardSpec::Corners() const {
  const int n = kind == BoardKind::kCharuco ? cols - 1 : cols;
  const int m = kind == BoardKind::kCharuco ? rows - 1 : rows;
  std::vector<Eigen::Vector3d> out;
  out.reserve(static_cast<size_t>(n) * m);
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < n; ++i) out.push_back(Corner(i, j));
  return out;
}

}  // namespace cvbar
