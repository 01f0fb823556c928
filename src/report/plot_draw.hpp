#pragma once
// Drawing helpers shared by the figures of src/report (private): axis ranges, a framed panel,
// lines and points, all through the PLplot table of the one PlotSession (plplot_api.hpp), and
// the one look of the fit and diagnose figures (palette, header, legend, samples at any
// density).

#include <array>
#include <cstddef>
#include <initializer_list>
#include <string>
#include <vector>

#include "lever/report/plot_session.hpp"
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

// --- The one style of the fit and diagnose figures -----------------------------------------

/// cmap0 of the fit and diagnose figures: what each colour means is the same in both.
enum StyleColour : PLINT {
  kBackground = 0,
  kInk = 1,
  kData = 2,        ///< measured samples
  kModel = 3,       ///< the primary model (least squares; diagnose's final model)
  kAltModel = 4,    ///< the graphical method's curve
  kGrid = 5,
  kBand = 6,        ///< +-1 sigma noise band
  kResidual = 7,    ///< residual of the primary model
  kBase = 8,        ///< diagnose's base model and its residual
  kLeftover = 9,    ///< an unexplained line
  kModelLine = 10,  ///< a model frequency
};
extern const std::array<PlotColour, 11> kStylePalette;

/// Character scale of axis labels and ticks.
inline constexpr double kTextScale = 0.62;

/// The title block over the top of the page (y from `y0` to 1): the title, then each line
/// smaller, centred. Leaves the character scale at kTextScale.
void header(const PlplotApi& pl, const std::string& title, const std::vector<std::string>& lines, double y0);

/// A frame with a light grid and labelled axes (`xlabels`: numbers under the x axis).
void frame(const PlplotApi& pl, const Viewport& v, Range x, Range y, bool xlabels);

/// How measured samples are drawn at a density: markers that shrink as samples grow, and
/// past kLineFrom samples a thin line through a decimated copy (only what is drawn is
/// decimated: the fit always uses every sample).
struct SampleLook {
  bool line = false;
  double marker_scale = 1.0;  ///< plssym scale of the markers
};
inline constexpr std::size_t kLineFrom = 1500;
SampleLook sample_look(std::size_t n);

/// At most 2 x buckets points of (x, y), x ascending: per bucket of equal x width the first
/// sample's minimum and maximum in time order, so that a thin line keeps the envelope and
/// every spike of the full series. Fewer points than 2 x buckets come back as they are.
void decimate(const std::vector<double>& x, const std::vector<double>& y, std::size_t buckets,
              std::vector<double>& xo, std::vector<double>& yo);

/// The samples in the look of sample_look(n_panel): markers (filled circles) or a thin line.
void samples(const PlplotApi& pl, const std::vector<double>& x, const std::vector<double>& y, PLINT colour,
             const SampleLook& look);

/// A vertical line at x over the current window's y range.
void vline(const PlplotApi& pl, double x, Range y, PLINT colour, PLINT style, double width);

/// One residual autocorrelation of an acf panel: rho_0 = 1 first, and its white band.
struct AcfSeries {
  const std::vector<double>* rho;
  double band;
  PLINT colour;
};

/// A residual autocorrelation panel (MATLAB's `resid`): the 95% band of a white sequence
/// (the last series' band shaded, every other band as dotted lines) and each series' rho_k
/// as stems at lags 1..min(K, max_lags), series side by side; x labels "lag (samples)".
void acf_panel(const PlplotApi& pl, const Viewport& v, const std::vector<AcfSeries>& series, std::size_t max_lags);

/// One legend entry: a line (style, width) or a marker.
struct LegendEntry {
  std::string text;
  PLINT colour;
  bool marker = false;
  PLINT style = 1;
  double width = 2.5;
};

/// The legend row under the header, framed, at page height `y_top` (0..1, top edge).
void legend(const PlplotApi& pl, const std::vector<LegendEntry>& entries, double y_top);

}  // namespace lever::plot
