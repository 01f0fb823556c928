// Test-report figure with PLplot (plot.hpp), drawn in the one PLplot session (plot_session.hpp).
#include "lever/report/plot.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "plot_draw.hpp"
#include "plplot_api.hpp"

namespace lever {

namespace {
// Palette (cmap0): index -> colour.
enum Colour : PLINT { kBackground = 0, kInk = 1, kData = 2, kLsq = 3, kGraphical = 4, kGrid = 5, kBand = 6, kResid = 7 };

constexpr std::array<PlotColour, 8> kPalette = {{{255, 255, 255},
                                                 {40, 40, 40},
                                                 {30, 30, 30},
                                                 {200, 40, 40},
                                                 {230, 140, 20},
                                                 {215, 215, 215},
                                                 {228, 233, 242},
                                                 {30, 90, 190}}};

using plot::Range;

Range padded(const std::vector<double>& a, const std::vector<double>& b, double frac, double min_span) {
  double lo = 1e300, hi = -1e300;
  for (const auto* v : {&a, &b}) {
    for (double x : *v) {
      if (!std::isfinite(x)) continue;
      lo = std::min(lo, x);
      hi = std::max(hi, x);
    }
  }
  if (lo > hi) return {-1.0, 1.0};
  double span = std::max(hi - lo, min_span);
  const double mid = 0.5 * (lo + hi);
  lo = mid - 0.5 * span * (1.0 + 2.0 * frac);
  hi = mid + 0.5 * span * (1.0 + 2.0 * frac);
  return {lo, hi};
}

void frame(double x0, double x1, double y0, double y1, Range xr, Range yr, bool xlabels) {
  const PlplotApi& pl = plplot();
  pl.plwidth(0.6);
  pl.pllsty(1);
  plot::axes(pl, {x0, x1, y0, y1}, xr, yr, "g", "g", kGrid);
  pl.plcol0(kInk);
  pl.plwidth(1.0);
  pl.plbox(xlabels ? "bcnst" : "bcst", 0.0, 0, "bcnstv", 0.0, 0);
}

void points(const std::vector<double>& x, const std::vector<double>& y, Colour c, double scale) {
  const PlplotApi& pl = plplot();
  pl.plssym(0.0, scale);
  plot::series_points(pl, x, y, c, 17);  // filled circle
}

void curve(const std::vector<double>& x, const std::vector<double>& y, Colour c, double width, PLINT style) {
  plot::series_line(plplot(), x, y, c, style, width);
}

/// Light band |y| <= s behind a residual panel, and the zero line.
void noise_band(Range xr, double s) {
  const PlplotApi& pl = plplot();
  if (s > 0.0) {
    PLFLT bx[4] = {xr.lo, xr.hi, xr.hi, xr.lo};
    PLFLT by[4] = {-s, -s, s, s};
    pl.plcol0(kBand);
    pl.plfill(4, bx, by);
  }
  PLFLT zx[2] = {xr.lo, xr.hi};
  PLFLT zy[2] = {0.0, 0.0};
  pl.plcol0(kInk);
  pl.plwidth(0.8);
  pl.plline(2, zx, zy);
  pl.plwidth(1.0);
}

void legend(bool with_graphical, bool with_lsq) {
  const PlplotApi& pl = plplot();
  // Fixed-size arrays: at most three entries (data, least squares, graphical).
  std::array<PLINT, 3> opt{}, lc{}, ls{}, sc{}, sn{}, tc{}, bcol{}, bpat{};
  std::array<PLFLT, 3> lw{}, ss{}, bsc{}, blw{};
  std::array<PLCHAR_VECTOR, 3> text{}, sym{};
  PLINT n = 0;
  auto add = [&](PLINT kind, PLCHAR_VECTOR t, Colour c, PLINT style, PLFLT width, PLINT nsym, PLCHAR_VECTOR s) {
    const auto k = static_cast<std::size_t>(n++);
    opt[k] = kind;
    text[k] = t;
    lc[k] = c;
    ls[k] = style;
    lw[k] = width;
    sc[k] = c;
    ss[k] = 1.1;
    sn[k] = nsym;
    sym[k] = s;
    tc[k] = kInk;
  };
  add(PL_LEGEND_SYMBOL, "optical lever data", kData, 1, 1.0, 1, "#(850)");  // Hershey filled circle
  if (with_lsq) add(PL_LEGEND_LINE, "two-body model, least squares", kLsq, 1, 2.5, 0, "");
  if (with_graphical) add(PL_LEGEND_LINE, "two-body model, graphical method", kGraphical, 2, 2.5, 0, "");
  PLFLT w = 0.0, h = 0.0;
  pl.plvpor(0.0, 1.0, 0.0, 1.0);
  pl.plwind(0.0, 1.0, 0.0, 1.0);
  pl.plwidth(1.0);
  pl.pllegend(&w, &h, PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX | PL_LEGEND_ROW_MAJOR,
           PL_POSITION_TOP | PL_POSITION_INSIDE, 0.0, 0.105, 0.04, kBackground, kGrid, 1, 1, n, n, opt.data(), 1.0,
           0.5, 2.0, 0.0, tc.data(), text.data(), bcol.data(), bpat.data(), bsc.data(), blw.data(), lc.data(),
           ls.data(), lw.data(), sc.data(), ss.data(), sn.data(), sym.data());
}
/// Model curves of both estimates on a fine grid over the record, time in ms after EOG.
struct Curves {
  double t_end_ms = 0.0;
  std::vector<double> t_ms, lsq_p, lsq_y, gr_p, gr_y;
};

Curves model_curves_of(const Report& report) {
  const FitSamples& s = report.samples;
  const TwoBodyModel& model = *report.model;
  double t_end_ms = 0.0;
  for (const auto* ch : {&s.pitch, &s.yaw}) {
    if (ch->size() > 0) t_end_ms = std::max(t_end_ms, ch->t_s.back() * 1000.0);
  }
  t_end_ms = std::max(t_end_ms, 10.0);
  const int n_curve = std::max(400, static_cast<int>(t_end_ms / 0.2));
  std::vector<double> tc_s(static_cast<std::size_t>(n_curve)), tc_ms(static_cast<std::size_t>(n_curve));
  for (int i = 0; i < n_curve; ++i) {
    tc_ms[static_cast<std::size_t>(i)] = t_end_ms * i / (n_curve - 1);
    tc_s[static_cast<std::size_t>(i)] = tc_ms[static_cast<std::size_t>(i)] / 1000.0;
  }
  std::vector<double> lsq_p, lsq_y, gr_p, gr_y;
  if (report.least_squares) model_curves(model, report.least_squares->value, tc_s, lsq_p, lsq_y);
  if (report.graphical) model_curves(model, report.graphical->value, tc_s, gr_p, gr_y);

  Curves c;
  c.t_end_ms = t_end_ms;
  c.t_ms = std::move(tc_ms);
  c.lsq_p = std::move(lsq_p);
  c.lsq_y = std::move(lsq_y);
  c.gr_p = std::move(gr_p);
  c.gr_y = std::move(gr_y);
  return c;
}

/// Data and residuals (data minus the primary model) of one channel, time in ms after EOG.
struct Panel {
  const char* label;
  std::vector<double> t, y, r;
  const std::vector<double>* lsq;
  const std::vector<double>* gr;
  double sigma;
};

std::array<Panel, 2> panels_of(const Report& report, const Curves& curves) {
  const FitSamples& s = report.samples;
  const TwoBodyModel& model = *report.model;
  std::array<Panel, 2> panels = {{{"pitch #gH#dn#u (mrad)", {}, {}, {}, &curves.lsq_p, &curves.gr_p, 0.0},
                                  {"yaw #gQ#dn#u (mrad)", {}, {}, {}, &curves.lsq_y, &curves.gr_y, 0.0}}};
  for (int c = 0; c < 2; ++c) {
    const ChannelSamples& ch = c == 0 ? s.pitch : s.yaw;
    Panel& p = panels[static_cast<std::size_t>(c)];
    std::vector<double> model_at;
    std::vector<double> unused;
    if (ch.size() > 0) {
      if (c == 0) {
        model_curves(model, report.value(), ch.t_s, model_at, unused);
      } else {
        model_curves(model, report.value(), ch.t_s, unused, model_at);
      }
    }
    for (std::size_t i = 0; i < ch.size(); ++i) {
      p.t.push_back(ch.t_s[i] * 1000.0);
      p.y.push_back(ch.value_mrad[i]);
      p.r.push_back(ch.value_mrad[i] - model_at[i]);
    }
    if (report.least_squares) {
      p.sigma = c == 0 ? report.least_squares->pitch.noise_mrad : report.least_squares->yaw.noise_mrad;
    } else {
      p.sigma = report.graphical->noise_mrad;
    }
  }

  return panels;
}

/// Title and the two lines of estimates above the panels.
std::array<std::string, 3> titles_of(const Report& report) {
  std::string title = fmt::format("{} — {}", report.model->rocket().name, report.context.input_path);
  if (!report.context.flight.empty()) title += fmt::format(" (flight {})", report.context.flight);
  const Mallaunch& m = report.mallaunch();
  const Params& v = report.value();
  const Params& sg = report.sigma();
  const std::string subtitle1 = fmt::format(
      "{} (1#gs):   #gH#dn0#u = {:.3f} ± {:.3f} mrad    #gQ#dn0#u = {:.3f} ± {:.3f} mrad    "
      "d#gH#dn0#u/dt = {:.0f} ± {:.0f} mrad/s    d#gQ#dn0#u/dt = {:.0f} ± {:.0f} mrad/s",
      report.least_squares ? "Least squares" : "Graphical method", v(0), sg(0), v(1), sg(1), v(2), sg(2), v(3), sg(3));
  const std::string subtitle2 = fmt::format(
      "#ga#dy#u = {:.2f} ± {:.2f} mrad    #ga#dz#u = {:.2f} ± {:.2f} mrad    "
      "vibration-induced mallaunch rate |#gw′| = |H#dperp#u|/I#dT#u at EOG = {:.1f} ± {:.1f} mrad/s  (C = {:.4f})",
      v(4), sg(4), v(5), sg(5), m.magnitude_mrad_s, m.sigma_mrad_s, m.c_factor);

  return {title, subtitle1, subtitle2};
}

/// The angle panel and the residual panel of one channel in columns x0..x1.
void draw_channel(const Panel& p, int c, double x0, double x1, const Range& xr, const Curves& curves, double text_scale) {
  const PlplotApi& pl = plplot();
  // Angle panel.
  std::vector<double> all = p.y;
  all.insert(all.end(), p.lsq->begin(), p.lsq->end());
  const Range yr = padded(all, *p.gr, 0.06, 0.5);
  frame(x0, x1, 0.36, 0.80, xr, yr, false);
  pl.plmtex("l", 4.2, 0.5, 0.5, p.label);
  pl.plschr(0.0, 0.8);
  pl.plmtex("t", 0.7, 0.0, 0.0, c == 0 ? "Pitch" : "Yaw");
  pl.plschr(0.0, text_scale);
  if (!p.gr->empty()) curve(curves.t_ms, *p.gr, kGraphical, 2.2, 2);
  if (!p.lsq->empty()) curve(curves.t_ms, *p.lsq, kLsq, 2.2, 1);
  points(p.t, p.y, kData, 1.2);
  // Residual panel.
  double rmax = 3.0 * p.sigma;
  for (double r : p.r) rmax = std::max(rmax, std::abs(r));
  const Range rr{-1.15 * rmax, 1.15 * rmax};
  frame(x0, x1, 0.09, 0.31, xr, rr, true);
  noise_band(xr, p.sigma);
  pl.plcol0(kInk);
  pl.plbox("bcst", 0.0, 0, "bcnstv", 0.0, 0);
  points(p.t, p.r, kResid, 1.0);
  pl.plcol0(kInk);
  pl.plmtex("l", 4.2, 0.5, 0.5, "residual (mrad)");
  pl.plmtex("b", 2.8, 0.5, 0.5, "time after end-of-guidance (ms)");
  pl.plschr(0.0, 0.55);
  pl.plmtex("t", 0.6, 1.0, 1.0, fmt::format("data − model;  band ±1#gs = ±{:.3f} mrad", p.sigma).c_str());
  pl.plschr(0.0, text_scale);
}

}  // namespace

void write_plot(const std::filesystem::path& path, const Report& report, const PlotOptions& options) {
  check_plot_name(path);
  const Curves curves = model_curves_of(report);
  const std::array<Panel, 2> panels = panels_of(report, curves);
  const std::array<std::string, 3> titles = titles_of(report);

  PlotSession session(path, options.width_px, options.height_px, kPalette);
  const PlplotApi& pl = session.pl();
  pl.plfont(1);
  constexpr double kText = 0.62;  // character scale of labels
  pl.plschr(0.0, kText);
  // Title block: title, two lines of estimates, legend row.
  pl.plvpor(0.0, 1.0, 0.865, 1.0);
  pl.plwind(0.0, 1.0, 0.0, 1.0);
  pl.plcol0(kInk);
  pl.plschr(0.0, 0.95);
  pl.plptex(0.5, 0.83, 1.0, 0.0, 0.5, titles[0].c_str());
  pl.plschr(0.0, 0.6);
  pl.plptex(0.5, 0.58, 1.0, 0.0, 0.5, titles[1].c_str());
  pl.plptex(0.5, 0.41, 1.0, 0.0, 0.5, titles[2].c_str());
  pl.plschr(0.0, kText);

  const Range xr{-0.02 * curves.t_end_ms, curves.t_end_ms * 1.02};
  const double col_x[2][2] = {{0.075, 0.485}, {0.575, 0.985}};
  for (int c = 0; c < 2; ++c) {
    draw_channel(panels[static_cast<std::size_t>(c)], c, col_x[c][0], col_x[c][1], xr, curves, kText);
  }
  legend(report.graphical.has_value(), report.least_squares.has_value());
  session.finish();
}

}  // namespace lever
