#include "calib/board_detector.h"

#include <algorithm>
#include <map>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "server/base/cli.h"

namespace cvbar {
namespace {

// BoardSpec's dictionary index i is OpenCV's dictionary i
// (server/sim/board_spec.h; charuco_test checks the marker counts).
static_assert(cv::aruco::DICT_4X4_50 == 0 && cv::aruco::DICT_5X5_50 == 4 &&
              cv::aruco::DICT_6X6_50 == 8 && cv::aruco::DICT_7X7_1000 == 15 &&
              cv::aruco::DICT_ARUCO_ORIGINAL == 16);

// b must pass Check().
cv::Ptr<cv::aruco::CharucoBoard> MakeCharuco(const BoardSpec& b) {
  return cv::aruco::CharucoBoard::create(
      b.cols, b.rows, static_cast<float>(b.square_m), static_cast<float>(b.marker_m),
      cv::aruco::getPredefinedDictionary(
          static_cast<cv::aruco::PREDEFINED_DICTIONARY_NAME>(ArucoDictionaryIndex(b.dictionary))));
}

// The half-size (px) of the cornerSubPix window for a ChArUco view: the
// window must stay inside the two squares' white border around the marker,
// (square - marker) / 2 wide, less ~1 px of blur; in [2, 5] (5: the
// chessboard's). The scale comes from the median spacing of neighbours.
int SubPixHalfWindow(const BoardSpec& b, const BoardObservation& v) {
  std::map<int, cv::Point2f> at;
  for (size_t k = 0; k < v.ids.size(); ++k) at[v.ids[k]] = v.corners[k];
  const int per_row = b.cols - 1;
  std::vector<double> spacing;
  for (const auto& [id, p] : at) {
    auto right = at.find(id + 1);
    if (id % per_row != per_row - 1 && right != at.end())
      spacing.push_back(cv::norm(right->second - p));
    auto below = at.find(id + per_row);
    if (below != at.end()) spacing.push_back(cv::norm(below->second - p));
  }
  if (spacing.empty()) return 2;
  std::nth_element(spacing.begin(), spacing.begin() + spacing.size() / 2, spacing.end());
  const double px_per_m = spacing[spacing.size() / 2] / b.square_m;
  const double border_px = 0.5 * (b.square_m - b.marker_m) * px_per_m;
  return std::clamp(static_cast<int>(border_px - 1.0), 2, 5);
}

}  // namespace

Status ParseBoardSize(const std::string& text, BoardSpec* out) {
  const std::string prefix = "charuco:";
  const bool charuco = text.rfind(prefix, 0) == 0;
  const std::string size = charuco ? text.substr(prefix.size()) : text;
  const size_t x = size.find('x');
  int cols = 0, rows = 0;
  if (x == std::string::npos || !cli::ParseValue(size.substr(0, x), &cols).ok() ||
      !cli::ParseValue(size.substr(x + 1), &rows).ok())
    return InvalidArgument("'" + text +
                           (charuco ? "' is not charuco:COLSxROWS" : "' is not COLSxROWS"));
  const int lo = charuco ? 3 : 2;
  if (cols < lo || cols > 100 || rows < lo || rows > 100)
    return InvalidArgument("'" + text + "': " +
                           (charuco ? "ChArUco squares must be in [3, 100] each"
                                    : "inner corners must be in [2, 100] each"));
  out->kind = charuco ? BoardKind::kCharuco : BoardKind::kChessboard;
  out->cols = cols;
  out->rows = rows;
  return OkStatus();
}

Status ParseDetector(const std::string& text, BoardDetectorKind* out) {
  if (text == "sb") {
    *out = BoardDetectorKind::kSectorBased;
  } else if (text == "classic") {
    *out = BoardDetectorKind::kClassic;
  } else {
    return InvalidArgument("'" + text + "' is not sb or classic");
  }
  return OkStatus();
}

std::vector<cv::Point3f> BoardObjectPoints(const BoardSpec& board) {
  std::vector<cv::Point3f> out;
  for (const Eigen::Vector3d& p : board.Corners())
    out.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), 0.0f);
  return out;
}

std::vector<cv::Point3f> ObjectPointsOf(const BoardSpec& board, const BoardObservation& view) {
  std::vector<cv::Point3f> all = BoardObjectPoints(board);
  if (view.ids.empty()) return all;
  std::vector<cv::Point3f> out;
  out.reserve(view.ids.size());
  for (int id : view.ids) out.push_back(all.at(static_cast<size_t>(id)));
  return out;
}

bool ViewUsable(const BoardSpec& board, const BoardObservation& view) {
  const int n = board.CornerCount();
  if (view.ids.empty()) return static_cast<int>(view.corners.size()) == n;
  if (view.ids.size() != view.corners.size() ||
      static_cast<int>(view.ids.size()) < board.min_corners)
    return false;
  std::vector<bool> seen(n, false);
  for (int id : view.ids) {
    if (id < 0 || id >= n || seen[id]) return false;
    seen[id] = true;
  }
  return true;
}

void CommonCorners(const BoardObservation& a, const BoardObservation& b, std::vector<int>* ids,
                   std::vector<cv::Point2f>* in_a, std::vector<cv::Point2f>* in_b) {
  ids->clear();
  in_a->clear();
  in_b->clear();
  auto id_of = [](const BoardObservation& v, size_t k) {
    return v.ids.empty() ? static_cast<int>(k) : v.ids[k];
  };
  std::map<int, size_t> where;
  for (size_t k = 0; k < b.corners.size(); ++k) where[id_of(b, k)] = k;
  for (size_t k = 0; k < a.corners.size(); ++k) {
    auto it = where.find(id_of(a, k));
    if (it == where.end()) continue;
    ids->push_back(it->first);
    in_a->push_back(a.corners[k]);
    in_b->push_back(b.corners[it->second]);
  }
}

namespace {

// Mean grey level of the 5x5 patch around p.
double Patch(const cv::Mat& grey, cv::Point2f p) {
  const int x = std::clamp(static_cast<int>(std::lround(p.x)) - 2, 0, grey.cols - 5);
  const int y = std::clamp(static_cast<int>(std::lround(p.y)) - 2, 0, grey.rows - 5);
  return cv::mean(grey(cv::Rect(x, y, 5, 5)))[0];
}

}  // namespace

void OrderBoardCorners(const cv::Mat& grey, const BoardSpec& board,
                       std::vector<cv::Point2f>* corners) {
  if (corners->size() != static_cast<size_t>(board.cols) * board.rows) return;
  // The square diagonally outside the first corner, against the one inside:
  // the outside one must be black (darker).
  // Detectors may hand back the grid mirrored: seen from its printed side,
  // the row direction turns clockwise (image y down) onto the column one.
  const int cols = board.cols;
  const cv::Point2f u = (*corners)[1] - (*corners)[0], v = (*corners)[cols] - (*corners)[0];
  if (u.x * v.y - u.y * v.x < 0)
    for (int j = 0; j < board.rows; ++j)
      std::reverse(corners->begin() + j * cols, corners->begin() + (j + 1) * cols);
  // The square between the first four corners has the colour of the one
  // diagonally outside the first corner; its neighbour along the row (or
  // the column, for a 2-wide grid) has the other colour.
  const auto square = [&](int i, int j) {
    const std::vector<cv::Point2f>& c = *corners;
    return Patch(grey, 0.25f * (c[j * cols + i] + c[j * cols + i + 1] + c[(j + 1) * cols + i] +
                                c[(j + 1) * cols + i + 1]));
  };
  if (cols < 3 && board.rows < 3) return;  // no neighbour to compare with
  const double first = square(0, 0), neighbour = cols >= 3 ? square(1, 0) : square(0, 1);
  if (first > neighbour) std::reverse(corners->begin(), corners->end());
}

Result<BoardObservation> DetectBoardView(const cv::Mat& image, const BoardSpec& board,
                                         const std::string& name) {
  CVBAR_RETURN_IF_ERROR(board.Check());
  cv::Mat grey = image;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  if (grey.type() != CV_8UC1) return InvalidArgument(name + ": not an 8-bit grey or colour image");
  BoardObservation view;
  view.name = name;
  try {
    if (board.kind == BoardKind::kCharuco) {
      const cv::Ptr<cv::aruco::CharucoBoard> charuco = MakeCharuco(board);
      std::vector<std::vector<cv::Point2f>> markers;
      std::vector<int> marker_ids;
      cv::aruco::detectMarkers(grey, charuco->dictionary, markers, marker_ids);
      int n = 0;
      if (!marker_ids.empty())
        n = cv::aruco::interpolateCornersCharuco(markers, marker_ids, grey, charuco, view.corners,
                                                 view.ids);
      // interpolateCornersCharuco's own refinement leaves ~0.5 px biases on
      // blurred views; a saddle refinement as for the chessboard brings the
      // corners to ~0.1 px, with its window kept off the markers' edges.
      if (n > 0) {
        const int half = SubPixHalfWindow(board, view);
        cv::cornerSubPix(
            grey, view.corners, cv::Size(half, half), cv::Size(-1, -1),
            cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-4));
      }
      if (n < board.min_corners || !ViewUsable(board, view))
        return NotFound(name + ": no " + board.Text() + " board found (" + std::to_string(n) +
                        " corners, need " + std::to_string(board.min_corners) + ")");
      return view;
    }
    const cv::Size size(board.cols, board.rows);
    bool found = false;
    if (board.detector == BoardDetectorKind::kSectorBased) {
      // The plain sector-based pass is ~5x faster than with
      // CALIB_CB_ACCURACY and the saddle refinement below sets the final
      // corners either way; the slower, more sensitive pass runs only where
      // the plain one finds nothing (low contrast, strong blur).
      found = cv::findChessboardCornersSB(grey, size, view.corners) ||
              cv::findChessboardCornersSB(grey, size, view.corners, cv::CALIB_CB_ACCURACY);
    } else {
      found = cv::findChessboardCorners(
          grey, size, view.corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
    }
    if (found)
      cv::cornerSubPix(grey, view.corners, cv::Size(5, 5), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-4));
    if (!found || view.corners.size() != static_cast<size_t>(board.cols) * board.rows)
      return NotFound(name + ": no " + board.Text() + " board found");
    OrderBoardCorners(grey, board, &view.corners);
  } catch (const cv::Exception& e) {
    return InvalidArgument(name + ": board detection failed: " + e.what());
  }
  return view;
}

Result<std::vector<cv::Point2f>> DetectBoard(const cv::Mat& image, const BoardSpec& board,
                                             const std::string& name) {
  Result<BoardObservation> view = DetectBoardView(image, board, name);
  if (!view.ok()) return view.status();
  if (view->ids.empty()) return view->corners;
  if (static_cast<int>(view->ids.size()) != board.CornerCount())
    return NotFound(name + ": only " + std::to_string(view->ids.size()) + " of " +
                    std::to_string(board.CornerCount()) + " " + board.Text() + " corners found");
  std::vector<cv::Point2f> sorted(view->corners.size());
  for (size_t k = 0; k < view->ids.size(); ++k) sorted[view->ids[k]] = view->corners[k];
  return sorted;
}

Result<cv::Mat> DrawCharucoBoard(const BoardSpec& board, int px_per_square, int margin_px) {
  if (board.kind != BoardKind::kCharuco) return InvalidArgument("--board: not a ChArUco board");
  CVBAR_RETURN_IF_ERROR(board.Check());
  if (px_per_square < 8 || px_per_square > 1000 || margin_px < 0 || margin_px > 10000)
    return InvalidArgument("ChArUco drawing: px_per_square in [8, 1000], margin in [0, 10000]");
  cv::Mat out;
  try {
    MakeCharuco(board)->draw(cv::Size(board.cols * px_per_square + 2 * margin_px,
                                      board.rows * px_per_square + 2 * margin_px),
                             out, margin_px, 1);
  } catch (const cv::Exception& e) {
    return Internal(std::string("ChArUco drawing failed: ") + e.what());
  }
  return out;
}

}  // namespace cvbar
