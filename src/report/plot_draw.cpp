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

namespace lever::plot {

const std::array<PlotColour, 11> kStylePalette = {{{255, 255, 255},
                                                   {40, 40, 40},
                                                   {60, 60, 60},
                                                   {200, 40, 40},
                                                   {230, 140, 20},
                                                   {215, 215, 215},
                                                   {228, 233, 242},
                                                   {30, 90, 190},
                                                   {140, 140, 140},
                                                   {170, 0, 170},
                                                   {60, 130, 60}}};

void header(const PlplotApi& pl, const std::string& title, const std::vector<std::string>& lines, double y0) {
  pl.plvpor(0.0, 1.0, y0, 1.0);
  pl.plwind(0.0, 1.0, 0.0, 1.0);
  pl.plcol0(kInk);
  pl.plschr(0.0, 0.95);
  pl.plptex(0.5, 0.83, 1.0, 0.0, 0.5, title.c_str());
  pl.plschr(0.0, 0.6);
  double y = 0.58;
  for (const std::string& line : lines) {
    pl.plptex(0.5, y, 1.0, 0.0, 0.5, line.c_str());
    y -= 0.17;
  }
  pl.plschr(0.0, kTextScale);
}

void frame(const PlplotApi& pl, const Viewport& v, Range x, Range y, bool xlabels) {
  pl.plwidth(0.6);
  pl.pllsty(1);
  axes(pl, v, x, y, "g", "g", kGrid);
  pl.plcol0(kInk);
  pl.plwidth(1.0);
  pl.plbox(xlabels ? "bcnst" : "bcst", 0.0, 0, "bcnstv", 0.0, 0);
}

SampleLook sample_look(std::size_t n) {
  SampleLook look;
  if (n >= kLineFrom) {
    look.line = true;
    return look;
  }
  // Full-size markers up to 120 samples a panel, then shrinking with the spacing of the
  // points (1/sqrt(n) keeps the inked area about constant), never below a quarter.
  look.marker_scale = n <= 120 ? 1.1 : std::max(0.25, 1.1 * std::sqrt(120.0 / static_cast<double>(n)));
  return look;
}

void decimate(const std::vector<double>& x, const std::vector<double>& y, std::size_t buckets,
              std::vector<double>& xo, std::vector<double>& yo) {
  const std::size_t n = std::min(x.size(), y.size());
  xo.clear();
  yo.clear();
  if (n <= 2 * buckets || buckets == 0 || !(x[n - 1] > x[0])) {
    xo.assign(x.begin(), x.begin() + static_cast<std::ptrdiff_t>(n));
    yo.assign(y.begin(), y.begin() + static_cast<std::ptrdiff_t>(n));
    return;
  }
  const double width = (x[n - 1] - x[0]) / static_cast<double>(buckets);
  std::size_t i = 0;
  while (i < n) {
    const auto b = static_cast<std::size_t>((x[i] - x[0]) / width);
    std::size_t lo = i, hi = i, j = i;
    for (; j < n && static_cast<std::size_t>((x[j] - x[0]) / width) == b; ++j) {
      if (y[j] < y[lo]) lo = j;
      if (y[j] > y[hi]) hi = j;
    }
    const std::size_t first = std::min(lo, hi), second = std::max(lo, hi);
    xo.push_back(x[first]);
    yo.push_back(y[first]);
    if (second != first) {
      xo.push_back(x[second]);
      yo.push_back(y[second]);
    }
    i = j;
  }
}

void samples(const PlplotApi& pl, const std::vector<double>& x, const std::vector<double>& y, PLINT colour,
             const SampleLook& look) {
  if (look.line) {
    std::vector<double> xd, yd;
    decimate(x, y, 1200, xd, yd);  // ~2400 vertices: finer than the panel's pixels
    series_line(pl, xd, yd, colour, 1, 0.5);
    return;
  }
  // A filled circle as a text glyph: the SVG defines it once and places it per sample (about
  // 60 bytes a marker), where a Hershey symbol is a dozen stroked paths (about 2 kB).
  const std::size_t n = std::min(x.size(), y.size());
  if (n == 0) return;
  PLFLT def = 0.0, scale = 0.0;
  pl.plgchr(&def, &scale);
  pl.plschr(0.0, 0.45 * look.marker_scale);
  pl.plcol0(colour);
  pl.plstring(static_cast<PLINT>(n), x.data(), y.data(), "●");
  pl.plschr(0.0, scale / (def > 0 ? def : 1.0));
}

void acf_panel(const PlplotApi& pl, const Viewport& v, const std::vector<AcfSeries>& series, std::size_t max_lags) {
  std::size_t lags = 1;
  double top = 0.0;
  for (const AcfSeries& s : series) {
    const std::size_t k_end = std::min(s.rho->size(), max_lags + 1);
    if (k_end > 1) lags = std::max(lags, k_end - 1);
    top = std::max(top, s.band);
    for (std::size_t k = 1; k < k_end; ++k)
      if (std::isfinite((*s.rho)[k])) top = std::max(top, std::abs((*s.rho)[k]));
  }
  top = std::min(1.0, 1.15 * top + 1e-3);
  const Range x{0.0, static_cast<double>(lags) + 0.6};
  const Range y{-top, top};
  frame(pl, v, x, y, true);
  for (std::size_t i = 0; i < series.size(); ++i) {
    const double b = series[i].band;
    if (!(b > 0.0)) continue;
    if (i + 1 == series.size()) {
      PLFLT bx[4] = {x.lo, x.hi, x.hi, x.lo};
      PLFLT by[4] = {-b, -b, b, b};
      pl.plcol0(kBand);
      pl.plfill(4, bx, by);
    } else {
      series_line(pl, {x.lo, x.hi}, {b, b}, series[i].colour, 3, 0.8);
      series_line(pl, {x.lo, x.hi}, {-b, -b}, series[i].colour, 3, 0.8);
    }
  }
  series_line(pl, {x.lo, x.hi}, {0.0, 0.0}, kInk, 1, 0.8);
  // Stems side by side at each lag, 0.3 of a lag apart.
  const double spread = series.size() > 1 ? 0.3 : 0.0;
  for (std::size_t i = 0; i < series.size(); ++i) {
    const AcfSeries& s = series[i];
    const double dx = series.size() > 1 ? spread * (static_cast<double>(i) / static_cast<double>(series.size() - 1) - 0.5) : 0.0;
    const std::size_t k_end = std::min(s.rho->size(), max_lags + 1);
    for (std::size_t k = 1; k < k_end; ++k) {
      const double xk = static_cast<double>(k) + dx;
      series_line(pl, {xk, xk}, {0.0, (*s.rho)[k]}, s.colour, 1, 2.0);
    }
  }
  pl.plcol0(kInk);
  pl.plbox("bc", 0.0, 0, "bc", 0.0, 0);
  pl.plmtex("l", 4.2, 0.5, 0.5, "autocorrelation");
  pl.plmtex("b", 2.8, 0.5, 0.5, "lag (samples)");
}

void vline(const PlplotApi& pl, double x, Range y, PLINT colour, PLINT style, double width) {
  series_line(pl, {x, x}, {y.lo, y.hi}, colour, style, width);
}

void legend(const PlplotApi& pl, const std::vector<LegendEntry>& entries, double y_top) {
  const std::size_t n = entries.size();
  std::vector<PLINT> opt(n), lc(n), ls(n), sc(n), sn(n), tc(n), bcol(n), bpat(n);
  std::vector<PLFLT> lw(n), ss(n), bsc(n), blw(n);
  std::vector<PLCHAR_VECTOR> text(n), sym(n);
  for (std::size_t k = 0; k < n; ++k) {
    const LegendEntry& e = entries[k];
    opt[k] = e.marker ? PL_LEGEND_SYMBOL : PL_LEGEND_LINE;
    text[k] = e.text.c_str();
    lc[k] = sc[k] = e.colour;
    ls[k] = e.style;
    lw[k] = e.width;
    ss[k] = 1.1;
    sn[k] = e.marker ? 1 : 0;
    sym[k] = e.marker ? "#(850)" : "";  // Hershey filled circle
    tc[k] = kInk;
  }
  PLFLT w = 0.0, h = 0.0;
  pl.plvpor(0.0, 1.0, 0.0, 1.0);
  pl.plwind(0.0, 1.0, 0.0, 1.0);
  pl.plwidth(1.0);
  pl.pllegend(&w, &h, PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX | PL_LEGEND_ROW_MAJOR,
              PL_POSITION_TOP | PL_POSITION_INSIDE, 0.0, 1.0 - y_top, 0.04, kBackground, kGrid, 1, 1,
              static_cast<PLINT>(n), static_cast<PLINT>(n), opt.data(), 1.0, 0.5, 2.0, 0.0, tc.data(), text.data(),
              bcol.data(), bpat.data(), bsc.data(), blw.data(), lc.data(), ls.data(), lw.data(), sc.data(), ss.data(),
              sn.data(), sym.data());
}

}  // namespace lever::plot
