// The sweep figure of `lever-fit plan` (plan_report.hpp), drawn in the one PlotSession: per
// swept quantity, sigma(|omega'|) with the target line on top and the chosen detection limit
// underneath, log-log.
#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "lever/report/plan_report.hpp"
#include "lever/report/plot_session.hpp"
#include "plot_draw.hpp"
#include "plplot_api.hpp"

namespace lever {

namespace {

struct Series {
  std::vector<double> x, sigma, limit;  // log10 values
};

// cmap0: 0 background, 1 ink, 2 sigma, 3 target, 4 limit.
constexpr std::array<PlotColour, 5> kPalette = {
    {{255, 255, 255}, {30, 30, 30}, {40, 90, 190}, {200, 40, 40}, {30, 150, 60}}};

plot::Range log_range(const std::vector<double>& v) { return plot::data_range({&v}, 0.05, 0.05); }

/// The finite points of a curve, joined and marked.
void draw(const PlplotApi& pl, const std::vector<double>& x, const std::vector<double>& y, PLINT colour) {
  std::vector<double> xs, ys;
  for (std::size_t i = 0; i < x.size(); ++i)
    if (std::isfinite(y[i])) {
      xs.push_back(x[i]);
      ys.push_back(y[i]);
    }
  plot::series_line(pl, xs, ys, colour, 1, 2.0);
  plot::series_points(pl, xs, ys, colour, 17);
}

}  // namespace

void write_plan_plot(const std::filesystem::path& path, const PlanResult& plan) {
  check_plot_name(path);  // the one name check (any case)
  std::vector<PlanSweep::Quantity> quantities;
  for (const PlanSweepRow& r : plan.sweep)
    if (std::find(quantities.begin(), quantities.end(), r.quantity) == quantities.end())
      quantities.push_back(r.quantity);
  if (quantities.empty()) throw std::invalid_argument("the plan has no sweep to plot");
  const std::string effect = effect_info(plan.request.sweep_effect).name;
  const std::string limit_unit = [&] {
    const auto& params = effect_info(plan.request.sweep_effect).params;
    return params.empty() ? std::string() : params.front().unit;
  }();

  PlotSession session(path, 1400, 900, kPalette);
  const PlplotApi& pl = session.pl();
  pl.plschr(0, 0.8);
  const double width = 0.86 / static_cast<double>(quantities.size());
  for (std::size_t c = 0; c < quantities.size(); ++c) {
    const PlanSweep::Quantity q = quantities[c];
    Series s;
    for (const PlanSweepRow& row : plan.sweep) {
      if (row.quantity != q) continue;
      s.x.push_back(std::log10(row.value));
      s.sigma.push_back(std::log10(row.mallaunch_sigma_mrad_s));
      s.limit.push_back(std::isfinite(row.detection_limit) ? std::log10(row.detection_limit) : NAN);
    }
    const char* xlabel = q == PlanSweep::Quantity::kRate ? "frame rate [Hz]" : "record length t#dend#u [ms]";
    const double x0 = 0.08 + c * (width + 0.04 / static_cast<double>(quantities.size()));
    const double xlo = s.x.front(), xhi = s.x.back();
    std::vector<double> sig = s.sigma;
    const double target = plan.request.target_sigma_mrad_s ? std::log10(*plan.request.target_sigma_mrad_s) : NAN;
    if (std::isfinite(target)) sig.push_back(target);
    plot::axes(pl, {x0, x0 + width - 0.04, 0.56, 0.93}, {xlo, xhi}, log_range(sig), "bclnstg", "bclnstvg", 1);
    pl.pllab("", "#gs(|#gw'|) [mrad/s]",
             std::isfinite(target)
                 ? fmt::format("predicted 1-sigma; red: target {:g} mrad/s", *plan.request.target_sigma_mrad_s).c_str()
                 : "predicted 1-sigma of the mallaunch rate");
    draw(pl, s.x, s.sigma, 2);
    if (std::isfinite(target)) {
      plot::series_line(pl, {xlo, xhi}, {target, target}, 3, 2, 2.0);
    }
    plot::axes(pl, {x0, x0 + width - 0.04, 0.09, 0.44}, {xlo, xhi}, log_range(s.limit), "bclnstg", "bclnstvg", 1);
    pl.pllab(xlabel, fmt::format("limit [{}]", limit_unit == "1" ? "factor - 1" : limit_unit).c_str(),
             fmt::format("{} detection limit (90% power)", effect).c_str());
    draw(pl, s.x, s.limit, 4);
  }
  session.finish();
}

}  // namespace lever
