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
using namespace plot;  // the one style of the fit and diagnose figures (plot_draw.hpp)

/// At most this many lags in the autocorrelation panel (MATLAB's `resid` shows 25).
constexpr std::size_t kAcfLags = 40;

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

/// Light band |y| <= s behind a residual panel, and the zero line.
void noise_band(const PlplotApi& pl, Range xr, double s) {
  if (s > 0.0) {
    PLFLT bx[4] = {xr.lo, xr.hi, xr.hi, xr.lo};
    PLFLT by[4] = {-s, -s, s, s};
    pl.plcol0(kBand);
    pl.plfill(4, bx, by);
  }
  series_line(pl, {xr.lo, xr.hi}, {0.0, 0.0}, kInk, 1, 0.8);
}

std::vector<LegendEntry> legend_of(bool with_graphical, bool with_lsq, const SampleLook& look) {
  std::vector<LegendEntry> e;
  e.push_back({"optical lever data", kData, !look.line, 1, 0.5});
  if (with_lsq) e.push_back({"two-body model, least squares", kModel});
  if (with_graphical) e.push_back({"two-body model, graphical method", kAltModel, false, 2});
  return e;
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
  const ChannelFit* fit = nullptr;  ///< the least-squares channel (its residual acf), if any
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
      p.fit = c == 0 ? &report.least_squares->pitch : &report.least_squares->yaw;
      p.sigma = p.fit->noise_mrad;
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

/// The angle panel and the residual panel of one channel in columns x0..x1: the samples
/// first, the model curves on top (at any density the model stays visible).
void draw_channel(const PlplotApi& pl, const Panel& p, int c, double x0, double x1, const Range& xr,
                  const Curves& curves, const SampleLook& look) {
  // Angle panel.
  std::vector<double> all = p.y;
  all.insert(all.end(), p.lsq->begin(), p.lsq->end());
  const Range yr = padded(all, *p.gr, 0.06, 0.5);
  frame(pl, {x0, x1, 0.50, 0.80}, xr, yr, false);
  pl.plmtex("l", 4.2, 0.5, 0.5, p.label);
  pl.plschr(0.0, 0.8);
  pl.plmtex("t", 0.7, 0.0, 0.0, c == 0 ? "Pitch" : "Yaw");
  pl.plschr(0.0, kTextScale);
  samples(pl, p.t, p.y, kData, look);
  if (!p.gr->empty()) series_line(pl, curves.t_ms, *p.gr, kAltModel, 2, 2.2);
  if (!p.lsq->empty()) series_line(pl, curves.t_ms, *p.lsq, kModel, 1, 2.2);
  // Residual panel.
  double rmax = 3.0 * p.sigma;
  for (double r : p.r) rmax = std::max(rmax, std::abs(r));
  const Range rr{-1.15 * rmax, 1.15 * rmax};
  frame(pl, {x0, x1, 0.29, 0.45}, xr, rr, true);
  noise_band(pl, xr, p.sigma);
  pl.plcol0(kInk);
  pl.plbox("bcst", 0.0, 0, "bcnstv", 0.0, 0);
  samples(pl, p.t, p.r, kResidual, look);
  pl.plcol0(kInk);
  pl.plmtex("l", 4.2, 0.5, 0.5, "residual (mrad)");
  pl.plmtex("b", 2.8, 0.5, 0.5, "time after end-of-guidance (ms)");
  pl.plschr(0.0, 0.55);
  pl.plmtex("t", 0.6, 1.0, 1.0, fmt::format("data − model;  band ±1#gs = ±{:.3f} mrad", p.sigma).c_str());
  pl.plschr(0.0, kTextScale);
  // Residual autocorrelation (the fit's whiteness test looks at these lags).
  if (p.fit == nullptr || p.fit->acf.size() < 2) return;
  acf_panel(pl, {x0, x1, 0.07, 0.20}, {{&p.fit->acf, p.fit->acf_band, kResidual}}, kAcfLags);
  pl.plschr(0.0, 0.55);
  pl.plmtex("t", 0.6, 1.0, 1.0,
            fmt::format("residual autocorrelation;  band ±{:.3f}: 95% of a white sequence's lags", p.fit->acf_band).c_str());
  pl.plschr(0.0, kTextScale);
}

}  // namespace

void write_plot(const std::filesystem::path& path, const Report& report, const PlotOptions& options) {
  check_plot_name(path);
  const Curves curves = model_curves_of(report);
  const std::array<Panel, 2> panels = panels_of(report, curves);
  const std::array<std::string, 3> titles = titles_of(report);

  PlotSession session(path, options.width_px, options.height_px, kStylePalette);
  const PlplotApi& pl = session.pl();
  pl.plfont(1);
  header(pl, titles[0], {titles[1], titles[2]}, 0.865);
  const SampleLook look = sample_look(std::max(panels[0].t.size(), panels[1].t.size()));
  const Range xr{-0.02 * curves.t_end_ms, curves.t_end_ms * 1.02};
  const double col_x[2][2] = {{0.075, 0.485}, {0.575, 0.985}};
  for (int c = 0; c < 2; ++c) {
    draw_channel(pl, panels[static_cast<std::size_t>(c)], c, col_x[c][0], col_x[c][1], xr, curves, look);
  }
  legend(pl, legend_of(report.graphical.has_value(), report.least_squares.has_value(), look), 0.895);
  session.finish();
}

}  // namespace lever
