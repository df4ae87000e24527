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

std::vector<double> round_ticks(double lo, double hi, int count) {
  if (!std::isfinite(lo) || !std::isfinite(hi)) return {0.0, 1.0};
  if (!(hi > lo)) hi = lo + std::max(1.0, std::abs(lo) * 1e-6);
  const double raw = (hi - lo) / std::max(1, count);
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  double step = magnitude;
  for (const double m : {1.0, 2.0, 5.0, 10.0})
    if (m * magnitude >= raw) {
      step = m * magnitude;
      break;
    }
  const double first = std::floor(lo / step + 1e-9) * step;
  // A step too small to move at this magnitude (or not finite): the bounds themselves.
  if (!std::isfinite(step) || step <= 0 || first + step == first) return {lo, hi};
  std::vector<double> ticks;
  for (int i = 0; i <= 4 * count + 2; ++i) {
    const double v = first + i * step;
    ticks.push_back(std::abs(v) < step * 1e-9 ? 0.0 : v);
    if (v >= hi - step * 1e-9) break;
  }
  return ticks;
}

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
  // Round ticks, the axes widened to the first and last; categories: one tick per name.
  const std::vector<double> yticks = round_ticks(y0, y1);
  y0 = yticks.front(), y1 = yticks.back();
  std::vector<double> xticks;
  if (!x_categories.empty()) {
    for (size_t i = 0; i < x_categories.size(); ++i) xticks.push_back(static_cast<double>(i));
    x0 = std::min(x0, 0.0) - 0.5, x1 = std::max(x1, xticks.back()) + 0.5;
  } else {
    xticks = round_ticks(x0, x1);
    x0 = xticks.front(), x1 = xticks.back();
  }
  const int pw = width - left - right, ph = height - top - bottom;
  auto px = [&](double x) { return left + static_cast<int>(std::lround((x - x0) / (x1 - x0) * pw)); };
  auto py = [&](double y) { return top + ph - static_cast<int>(std::lround((ty(y) - y0) / (y1 - y0) * ph)); };
  const cv::Scalar axis(60, 60, 60), grid(225, 225, 225);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  for (size_t k = 0; k < xticks.size(); ++k) {
    const int gx = px(xticks[k]);
    cv::line(img, {gx, top}, {gx, top + ph}, grid);
    // Category names alternate between two rows so that neighbours do not overlap.
    const std::string text = x_categories.empty() ? tick_text(xticks[k]) : x_categories[k];
    const int w = cv::getTextSize(text, font, 0.4, 1, nullptr).width;
    const int row = x_categories.empty() ? 0 : static_cast<int>(k % 2) * 14;
    cv::putText(img, text, {gx - w / 2, top + ph + 18 + row}, font, 0.4, axis, 1, cv::LINE_AA);
  }
  for (const double yv : yticks) {
    const int gy = top + ph - static_cast<int>(std::lround((yv - y0) / (y1 - y0) * ph));
    cv::line(img, {left, gy}, {left + pw, gy}, grid);
    cv::putText(img, tick_text(log_y ? std::pow(10.0, yv) : yv), {8, gy + 4}, font, 0.4, axis, 1, cv::LINE_AA);
  }
  cv::rectangle(img, {left, top}, {left + pw, top + ph}, axis);
  cv::putText(img, title, {left, 26}, font, 0.6, axis, 1, cv::LINE_AA);
  cv::putText(img, x_label, {left + pw / 2 - 40, height - 10}, font, 0.5, axis, 1, cv::LINE_AA);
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
