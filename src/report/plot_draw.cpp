// Drawing helpers of the figures (plot_draw.hpp).
#include "plot_draw.hpp"

#include <algorithm>
#include <cmath>

namespace lever::plot {

Range data_range(std::initializer_list<const std::vector<double>*> series, double pad_fraction, double min_pad) {
  double lo = 1e300, hi = -1e300;
  for (const std::vector<double>* v : series)
    for (double x : *v)
      if (std::isfinite(x)) {
        lo = std::min(lo, x);
        hi = std::max(hi, x);
      }
  if (lo > hi) return {-1.0, 1.0};
  const double pad = std::max(pad_fraction * (hi - lo), min_pad);
  return {lo - pad, hi + pad};
}

void axes(const PlplotApi& pl, const Viewport& v, Range x, Range y, const char* xopt, const char* yopt, PLINT colour) {
  pl.plvpor(v.x0, v.x1, v.y0, v.y1);
  pl.plwind(x.lo, x.hi, y.lo, y.hi);
  pl.plcol0(colour);
  pl.plbox(xopt, 0.0, 0, yopt, 0.0, 0);
}

void series_line(const PlplotApi& pl, const std::vector<double>& x, const std::vector<double>& y, PLINT colour,
                 PLINT style, double width) {
  const std::size_t n = std::min(x.size(), y.size());
  if (n < 2) return;
  pl.plcol0(colour);
  pl.pllsty(style);
  pl.plwidth(width);
  pl.plline(static_cast<PLINT>(n), x.data(), y.data());
  pl.pllsty(1);
  pl.plwidth(1.0);
}

void series_points(const PlplotApi& pl, const std::vector<double>& x, const std::vector<double>& y, PLINT colour,
                   PLINT symbol) {
  const std::size_t n = std::min(x.size(), y.size());
  if (n == 0) return;
  pl.plcol0(colour);
  pl.plpoin(static_cast<PLINT>(n), x.data(), y.data(), symbol);
}

}  // namespace lever::plot
