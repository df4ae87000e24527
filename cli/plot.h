// Small PNG plots drawn with OpenCV (training curves, evaluation figures): line series on
// linear axes with round ticks (1, 2 or 5 times a power of ten), category names on the x axis
// where given, a title and a legend. No plotting dependency beyond OpenCV.
#pragma once

#include <string>
#include <vector>

namespace ttvla::cli {

struct PlotSeries {
  std::string label;  // empty: not in the legend
  std::vector<double> x, y;
  int r = 0, g = 0, b = 0;  // colour
  bool markers = false;     // draw a dot at each point
  bool lines = true;        // join the points
};

struct LinePlot {
  std::string title, x_label, y_label;
  std::vector<PlotSeries> series;
  int width = 900, height = 500;
  bool log_y = false;  // base-10 log axis (non-positive values are skipped)
  // Names of the categories at x = 0, 1, ...: ticks at those x, labelled (e.g. task ids).
  std::vector<std::string> x_categories;
  // Writes the PNG; throws std::runtime_error naming the path if it cannot be written.
  void save(const std::string& path) const;
};

// Round tick values covering [lo, hi]: about `count` steps of 1, 2 or 5 times a power of ten,
// the first at or below lo and the last at or above hi.
std::vector<double> round_ticks(double lo, double hi, int count = 5);

}  // namespace ttvla::cli
