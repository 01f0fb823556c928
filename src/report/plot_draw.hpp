#pragma once
// Drawing helpers shared by the figures of src/report (private): axis ranges, a framed panel,
// lines and points, all through the PLplot table of the one PlotSession (plplot_api.hpp).

#include <initializer_list>
#include <vector>

#include "plplot_api.hpp"

namespace lever::plot {

struct Range {
  double lo, hi;
};

/// The range of the finite values of all series, widened by max(pad_fraction x span,
/// min_pad) on each side; {-1, 1} when there is no finite value.
Range data_range(std::initializer_list<const std::vector<double>*> series, double pad_fraction, double min_pad);

/// Viewport (normalised page coordinates) and world window of a panel.
struct Viewport {
  double x0, x1, y0, y1;
};

/// Sets the viewport and window and draws the box in `colour` with PLplot's plbox options.
void axes(const PlplotApi& pl, const Viewport& v, Range x, Range y, const char* xopt, const char* yopt, PLINT colour);

/// A polyline in `colour`, line style and width; the style and width are reset to 1 after.
void series_line(const PlplotApi& pl, const std::vector<double>& x, const std::vector<double>& y, PLINT colour,
                 PLINT style, double width);

/// Symbols `symbol` (PLplot code, e.g. 17 filled circle) at the points, in `colour`.
void series_points(const PlplotApi& pl, const std::vector<double>& x, const std::vector<double>& y, PLINT colour,
                   PLINT symbol);

}  // namespace lever::plot
