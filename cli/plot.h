// Small PNG plots drawn with OpenCV (training curves, evaluation figures): line series on
// linear axes with ticks, a title and a legend. No plotting dependency beyond OpenCV.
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
  // Writes the PNG; throws std::runtime_error naming the path if it cannot be written.
  void save(const std::string& path) const;
};

}  // namespace ttvla::cli
