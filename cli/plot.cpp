// LinePlot: see plot.h.
#include "plot.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace ttvla::cli {
namespace {

std::string tick_text(double v) {
  char buf[32];
  if (v != 0 && (std::abs(v) >= 1e4 || std::abs(v) < 1e-2))
    std::snprintf(buf, sizeof buf, "%.1e", v);
  else
    std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

}  // namespace

void LinePlot::save(const std::string& path) const {
  const int left = 80, right = 20, top = 40, bottom = 60;
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  auto ty = [&](double y) { return log_y ? std::log10(y) : y; };
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || (log_y && s.y[i] <= 0)) continue;
      x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, ty(s.y[i])), y1 = std::max(y1, ty(s.y[i]));
    }
  if (!std::isfinite(x0)) x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  if (x1 - x0 < 1e-12) x1 = x0 + 1;
  if (y1 - y0 < 1e-12) y0 -= 0.5, y1 += 0.5;
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad, y1 += pad;
  const int pw = width - left - right, ph = height - top - bottom;
  auto px = [&](double x) { return left + static_cast<int>(std::lround((x - x0) / (x1 - x0) * pw)); };
  auto py = [&](double y) { return top + ph - static_cast<int>(std::lround((ty(y) - y0) / (y1 - y0) * ph)); };
  const cv::Scalar axis(60, 60, 60), grid(225, 225, 225);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  for (int k = 0; k <= 5; ++k) {
    const double xv = x0 + (x1 - x0) * k / 5, yv = y0 + (y1 - y0) * k / 5;
    const int gx = left + pw * k / 5, gy = top + ph - ph * k / 5;
    cv::line(img, {gx, top}, {gx, top + ph}, grid);
    cv::line(img, {left, gy}, {left + pw, gy}, grid);
    cv::putText(img, tick_text(xv), {gx - 18, top + ph + 20}, font, 0.4, axis, 1, cv::LINE_AA);
    cv::putText(img, tick_text(log_y ? std::pow(10.0, yv) : yv), {8, gy + 4}, font, 0.4, axis, 1, cv::LINE_AA);
  }
  cv::rectangle(img, {left, top}, {left + pw, top + ph}, axis);
  cv::putText(img, title, {left, 26}, font, 0.6, axis, 1, cv::LINE_AA);
  cv::putText(img, x_label, {left + pw / 2 - 40, height - 15}, font, 0.5, axis, 1, cv::LINE_AA);
  cv::putText(img, y_label, {8, top - 10}, font, 0.45, axis, 1, cv::LINE_AA);
  int legend_y = top + 18;
  for (const auto& s : series) {
    const cv::Scalar colour(s.b, s.g, s.r);
    cv::Point prev;
    bool have_prev = false;
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]) || (log_y && s.y[i] <= 0)) {
        have_prev = false;
        continue;
      }
      const cv::Point p(px(s.x[i]), py(s.y[i]));
      if (have_prev && s.lines) cv::line(img, prev, p, colour, 2, cv::LINE_AA);
      if (s.markers) cv::circle(img, p, 4, colour, cv::FILLED, cv::LINE_AA);
      prev = p, have_prev = true;
    }
    if (s.label.empty()) continue;
    cv::line(img, {left + pw - 300, legend_y - 4}, {left + pw - 275, legend_y - 4}, colour, 2);
    cv::putText(img, s.label, {left + pw - 270, legend_y}, font, 0.45, axis, 1, cv::LINE_AA);
    legend_y += 18;
  }
  if (!cv::imwrite(path, img)) throw std::runtime_error("cannot write plot '" + path + "'");
}

}  // namespace ttvla::cli
