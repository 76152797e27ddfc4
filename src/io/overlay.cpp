#include <cmath>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "holdsite/io/image_io.hpp"
#include "holdsite/units.hpp"

namespace holdsite {

OwnedImage draw_overlay(Gray8View gray, const Holdsite* hs, int count, const PJWindow& window, int k) {
  if (k < 1) k = 1;
  cv::Mat g(gray.height, gray.width, CV_8UC1);
  for (int y = 0; y < gray.height; ++y) std::memcpy(g.ptr(y), gray.row(y), static_cast<std::size_t>(gray.width));
  cv::Mat big, bgr;
  cv::resize(g, big, cv::Size(gray.width * k, gray.height * k), 0, 0, cv::INTER_NEAREST);
  cv::cvtColor(big, bgr, cv::COLOR_GRAY2BGR);
  for (int i = count - 1; i >= 0; --i) {
    const Holdsite& h = hs[i];
    const double t = deg_to_rad(h.angle_deg);
    const double ex = std::cos(t), ey = std::sin(t);   // closing direction
    const double px = -ey, py = ex;                    // across it
    // Pixel centres: input pixel (x, y) covers [x, x+1) · k in the enlarged picture.
    const double cx = (h.x + 0.5) * k, cy = (h.y + 0.5) * k;
    const double reach = (window.Lp / 2.0 + window.Lm / 2.0) * k;
    const double half = window.W / 2.0 * k;
    const cv::Scalar colour = i == 0 ? cv::Scalar(40, 40, 255) : (i == 1 ? cv::Scalar(0, 200, 255) : cv::Scalar(80, 220, 80));
    const int thick = std::max(2, k / 2 + 1);
    for (int side = -1; side <= 1; side += 2) {
      const double jx = cx + side * reach * ex, jy = cy + side * reach * ey;
      cv::line(bgr, cv::Point(static_cast<int>(std::lround(jx - half * px)), static_cast<int>(std::lround(jy - half * py))),
               cv::Point(static_cast<int>(std::lround(jx + half * px)), static_cast<int>(std::lround(jy + half * py))), colour,
               thick, cv::LINE_AA);
    }
    cv::line(bgr, cv::Point(static_cast<int>(std::lround(cx - reach * ex)), static_cast<int>(std::lround(cy - reach * ey))),
             cv::Point(static_cast<int>(std::lround(cx + reach * ex)), static_cast<int>(std::lround(cy + reach * ey))), colour, 1,
             cv::LINE_AA);
    cv::circle(bgr, cv::Point(static_cast<int>(cx), static_cast<int>(cy)), std::max(2, k / 2), colour, -1, cv::LINE_AA);
    cv::putText(bgr, std::to_string(h.rank), cv::Point(static_cast<int>(cx + half + 2), static_cast<int>(cy - half)),
                cv::FONT_HERSHEY_SIMPLEX, 0.4 + 0.1 * k, colour, 1 + k / 4, cv::LINE_AA);
  }
  OwnedImage out;
  out.width = bgr.cols;
  out.height = bgr.rows;
  out.channels = 3;
  out.bytes_per_sample = 1;
  const std::size_t row_bytes = static_cast<std::size_t>(bgr.cols) * 3;
  out.bytes.resize(row_bytes * static_cast<std::size_t>(bgr.rows));
  for (int y = 0; y < bgr.rows; ++y) std::memcpy(out.bytes.data() + y * row_bytes, bgr.ptr(y), row_bytes);
  return out;
}

}  // namespace holdsite
