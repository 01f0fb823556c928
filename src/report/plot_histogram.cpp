// Histogram of mallaunch rates (plot_histogram.hpp), drawn in the one PLplot session.
#include "lever/report/plot_histogram.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include <fmt/format.h>

#include "lever/estimation/mallaunch.hpp"
#include "lever/report/plot_session.hpp"
#include "plot_draw.hpp"
#include "plplot_api.hpp"

namespace lever {

namespace {

/// Linear interpolation between order statistics (sorted input).
double quantile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return std::nan("");
  const double pos = q * static_cast<double>(sorted.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (pos - static_cast<double>(lo)) * (sorted[hi] - sorted[lo]);
}

std::string stats_line(const std::vector<double>& sorted, double goal) {
  if (sorted.empty()) return "no fitted flights";
  const std::size_t n = sorted.size();
  const auto above = static_cast<std::size_t>(sorted.end() - std::upper_bound(sorted.begin(), sorted.end(), goal));
  return fmt::format("{} fitted flights: median {:.2f} mrad/s, 90th percentile {:.2f}, max {:.2f}; {} above the goal ({:.1f}%)",
                     n, quantile(sorted, 0.5), quantile(sorted, 0.9), sorted.back(), above,
                     100.0 * static_cast<double>(above) / static_cast<double>(n));
}

void draw_bars(const PlplotApi& pl, const RateHistogram& h, double goal) {
  for (std::size_t k = 0; k < h.counts.size(); ++k) {
    const double c = h.counts[k];
    if (c <= 0.0) continue;
    const double x0 = static_cast<double>(k) * h.width, x1 = x0 + h.width;
    PLFLT x[4] = {x0, x1, x1, x0};
    PLFLT y[4] = {0.0, 0.0, c, c};
    pl.plcol0(x0 + 0.5 * h.width > goal ? 3 : 2);
    pl.plfill(4, x, y);
    pl.plcol0(1);
    pl.plwidth(0.5);
    pl.plline(4, x, y);
  }
}

void draw_goal(const PlplotApi& pl, double goal, double xmax, double ymax) {
  plot::series_line(pl, {goal, goal}, {0.0, ymax}, 3, 2, 2.5);
  pl.plschr(0.0, 0.7);
  pl.plptex(goal + 0.01 * xmax, 0.94 * ymax, 1.0, 0.0, 0.0, fmt::format("goal {:g} mrad/s", goal).c_str());
}

}  // namespace

RateHistogram rate_histogram(const std::vector<double>& rates, double goal) {
  const std::size_t n = rates.size();
  const double max_rate = n > 0 ? rates.back() : 0.0;
  const double xmax_wanted = std::max(1.6 * goal, 1.08 * max_rate);
  const int bins_wanted =
      std::clamp(static_cast<int>(std::sqrt(static_cast<double>(std::max<std::size_t>(n, 1)))) * 2, 12, 60);
  const int per_goal = std::max(1, static_cast<int>(std::round(goal / (xmax_wanted / bins_wanted))));
  RateHistogram h;
  h.width = goal / per_goal;
  const int bins = std::max(1, static_cast<int>(std::ceil(xmax_wanted / h.width)));
  h.counts.assign(static_cast<std::size_t>(bins), 0.0);
  for (double r : rates) {
    const int b = std::clamp(static_cast<int>(std::floor(r / h.width)), 0, bins - 1);
    h.counts[static_cast<std::size_t>(b)] += 1.0;
  }
  return h;
}

void write_mallaunch_histogram(const std::filesystem::path& file, const std::vector<double>& rates_in,
                               const std::string& title) {
  std::vector<double> rates = rates_in;
  std::sort(rates.begin(), rates.end());
  const double goal = kMallaunchGoal_mrad_s;
  const RateHistogram h = rate_histogram(rates, goal);
  const double xmax = static_cast<double>(h.counts.size()) * h.width;
  const double ymax = std::max(1.0, *std::max_element(h.counts.begin(), h.counts.end())) * 1.18;
  static constexpr std::array<PlotColour, 6> kPalette = {
      {{255, 255, 255}, {40, 40, 40}, {45, 110, 180}, {205, 60, 50}, {215, 215, 215}, {120, 120, 120}}};
  PlotSession session(file, 1400, 860, kPalette);
  const PlplotApi& pl = session.pl();
  pl.plfont(1);
  pl.plschr(0.0, 0.8);
  pl.plwidth(0.6);
  plot::axes(pl, {0.09, 0.97, 0.12, 0.84}, {0.0, xmax}, {0.0, ymax}, "g", "g", 4);
  draw_bars(pl, h, goal);
  pl.plcol0(1);
  pl.plwidth(1.0);
  pl.plbox("bcnst", 0.0, 0, "bcnstv", 0.0, 0);
  draw_goal(pl, goal, xmax, ymax);
  pl.plcol0(1);
  pl.plschr(0.0, 0.8);
  pl.pllab("vibration-induced mallaunch rate |#gw′| = |H#dperp#u|/I#dT#u at EOG  (mrad/s)", "flights", "");
  pl.plschr(0.0, 1.0);
  pl.plmtex("t", 3.2, 0.5, 0.5, fmt::format("Mallaunch rates of a batch — {}", title).c_str());
  pl.plschr(0.0, 0.7);
  pl.plmtex("t", 1.4, 0.5, 0.5, stats_line(rates, goal).c_str());
  pl.plschr(0.0, 0.65);
  pl.plcol0(1);
  pl.plptex(0.99 * xmax, 0.94 * ymax, 1.0, 0.0, 1.0, "bars: blue at or below the goal, red above it");
  session.finish();
}

}  // namespace lever
