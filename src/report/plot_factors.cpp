// The per-flight estimates of shared factors against their pooled value (plot_factors.hpp),
// drawn in the one PlotSession (plot_session.hpp) in the style of plot_draw.hpp.
#include "lever/report/plot_factors.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "lever/report/plot_session.hpp"
#include "plot_draw.hpp"
#include "plplot_api.hpp"

namespace lever {

namespace {
using namespace plot;

/// The y range of a panel: the estimates and the pooled band, not the error bars: a flight
/// that barely sees a factor has a bar many times the spread of the others (it is clipped at
/// the frame), and scaling to it would flatten every other flight onto the pooled line.
Range panel_range(const FactorEstimates& f) {
  const std::vector<double> band{f.pooled - f.pooled_sigma, f.pooled + f.pooled_sigma};
  return data_range({&f.own, &band}, 0.08, 1e-9);
}

void draw_factor(const PlplotApi& pl, const Viewport& v, const FactorEstimates& f, const std::vector<bool>& odd,
                 bool xlabels) {
  const auto n = f.own.size();
  const Range x{0.0, static_cast<double>(n) + 1.0};
  const Range y = panel_range(f);
  frame(pl, v, x, y, xlabels);
  // The pooled band first, under everything else.
  PLFLT bx[4] = {x.lo, x.hi, x.hi, x.lo};
  PLFLT by[4] = {f.pooled - f.pooled_sigma, f.pooled - f.pooled_sigma, f.pooled + f.pooled_sigma,
                 f.pooled + f.pooled_sigma};
  pl.plcol0(kBand);
  pl.plfill(4, bx, by);
  series_line(pl, {x.lo, x.hi}, {f.pooled, f.pooled}, kModel, 1, 2.2);
  pl.plcol0(kInk);
  pl.plwidth(1.0);
  pl.plbox(xlabels ? "bcnst" : "bcst", 0.0, 0, "bcnstv", 0.0, 0);  // the band hid the frame's grid
  pl.plmtex("l", 5.2, 0.5, 0.5, fmt::format("{} (on the file's value)", f.name).c_str());
  pl.plschr(0.0, 0.55);
  pl.plmtex("t", 0.6, 1.0, 1.0,
            fmt::format("pooled {:.6g} ± {:.2g}", f.pooled, f.pooled_sigma).c_str());
  pl.plschr(0.0, kTextScale);
  // 1-sigma bars, then the estimates: one marker per flight, the named ones in their colour.
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<double> xi, yi, lo, hi;
    for (std::size_t i = 0; i < n; ++i) {
      const bool named = i < odd.size() && odd[i];
      if (named != (pass == 1) || !std::isfinite(f.own[i])) continue;
      xi.push_back(static_cast<double>(i) + 1.0);
      yi.push_back(f.own[i]);
      const double s = i < f.own_sigma.size() && std::isfinite(f.own_sigma[i]) ? f.own_sigma[i] : 0.0;
      lo.push_back(f.own[i] - s);
      hi.push_back(f.own[i] + s);
    }
    if (xi.empty()) continue;
    const PLINT colour = pass == 1 ? kLeftover : kData;
    pl.plcol0(colour);
    pl.plwidth(0.8);
    pl.plerry(static_cast<PLINT>(xi.size()), xi.data(), lo.data(), hi.data());
    pl.plwidth(1.0);
    SampleLook look = sample_look(n);
    look.line = false;  // every flight a marker, however many
    samples(pl, xi, yi, colour, look);
  }
}

}  // namespace

void write_factor_plot(const std::filesystem::path& path, const FactorFigure& figure) {
  check_plot_name(path);
  PlotSession session(path, 1600, 1000, kStylePalette);
  const PlplotApi& pl = session.pl();
  pl.plfont(1);
  header(pl, figure.title, figure.lines, 0.865);
  const std::size_t k = std::max<std::size_t>(figure.factors.size(), 1);
  const double top = 0.80, bottom = 0.09, gap = 0.035;
  const double h = (top - bottom - gap * static_cast<double>(k - 1)) / static_cast<double>(k);
  for (std::size_t i = 0; i < figure.factors.size(); ++i) {
    const double y1 = top - static_cast<double>(i) * (h + gap);
    const bool last = i + 1 == figure.factors.size();
    draw_factor(pl, {0.09, 0.985, y1 - h, y1}, figure.factors[i], figure.odd, last);
    if (!last) continue;
    pl.plcol0(kInk);
    pl.plmtex("b", 2.8, 0.5, 0.5, "flight (input order)");
  }
  legend(pl,
         {{"a flight's own estimate ± 1σ", kData, true, 1, 0.5},
          {"named by the homogeneity test", kLeftover, true, 1, 0.5},
          {"pooled value (band ± 1σ)", kModel}},
         0.895);
  session.finish();
}

}  // namespace lever
