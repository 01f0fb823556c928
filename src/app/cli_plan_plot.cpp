// The sweep figure of `lever-fit plan` (cli_plan.hpp): per swept quantity, sigma(|omega'|)
// with the target line on top and the chosen detection limit underneath, log-log.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

#include <fmt/format.h>
#include <plplot.h>

#include "lever/app/cli_plan.hpp"

namespace lever {

namespace {

std::mutex g_plan_plot_mutex;  // PLplot keeps global state

struct Series {
  std::vector<double> x, sigma, limit;  // log10 values
};

void log_range(const std::vector<double>& v, double& lo, double& hi) {
  lo = 1e300;
  hi = -1e300;
  for (double x : v)
    if (std::isfinite(x)) {
      lo = std::min(lo, x);
      hi = std::max(hi, x);
    }
  if (lo > hi) lo = -1, hi = 1;
  const double pad = std::max(0.05 * (hi - lo), 0.05);
  lo -= pad;
  hi += pad;
}

void draw(const std::vector<double>& x, const std::vector<double>& y, PLINT colour) {
  std::vector<double> xs, ys;
  for (std::size_t i = 0; i < x.size(); ++i)
    if (std::isfinite(y[i])) {
      xs.push_back(x[i]);
      ys.push_back(y[i]);
    }
  if (xs.empty()) return;
  plcol0(colour);
  plwidth(2.0);
  plline(static_cast<PLINT>(xs.size()), xs.data(), ys.data());
  plpoin(static_cast<PLINT>(xs.size()), xs.data(), ys.data(), 17);
  plwidth(1.0);
}

}  // namespace

void write_plan_plot(const std::filesystem::path& path, const PlanResult& plan) {
  const std::string ext = path.extension().string();
  const char* device = ext == ".png" ? "pngcairo" : (ext == ".svg" ? "svgcairo" : nullptr);
  if (!device) throw std::invalid_argument(fmt::format("{}: unsupported plot format", path.string()));
  std::vector<PlanSweep::Quantity> quantities;
  for (const PlanSweepRow& r : plan.sweep)
    if (std::find(quantities.begin(), quantities.end(), r.quantity) == quantities.end()) quantities.push_back(r.quantity);
  if (quantities.empty()) throw std::invalid_argument("the plan has no sweep to plot");
  const std::string effect = effect_info(plan.request.sweep_effect).name;
  const std::string limit_unit = [&] {
    const auto& params = effect_info(plan.request.sweep_effect).params;
    return params.empty() ? std::string() : params.front().unit;
  }();

  const std::filesystem::path tmp = path.parent_path() / fmt::format(".{}.tmp", path.filename().string());
  {
    std::lock_guard<std::mutex> lock(g_plan_plot_mutex);
    plsdev(device);
    plsfnam(tmp.c_str());
    plspage(0, 0, 1400, 900, 0, 0);
    PLINT r[] = {255, 30, 40, 200, 30};
    PLINT g[] = {255, 30, 90, 40, 150};
    PLINT b[] = {255, 30, 190, 40, 60};
    plscmap0(r, g, b, 5);  // 0 background, 1 ink, 2 sigma, 3 target, 4 limit
    plinit();
    pladv(0);
    plschr(0, 0.8);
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
      double lo, hi;
      log_range(sig, lo, hi);
      plvpor(x0, x0 + width - 0.04, 0.56, 0.93);
      plwind(xlo, xhi, lo, hi);
      plcol0(1);
      plbox("bclnstg", 0, 0, "bclnstvg", 0, 0);
      pllab("", "#gs(|#gw'|) [mrad/s]",
            std::isfinite(target) ? fmt::format("predicted 1-sigma; red: target {:g} mrad/s",
                                                *plan.request.target_sigma_mrad_s).c_str()
                                  : "predicted 1-sigma of the mallaunch rate");
      draw(s.x, s.sigma, 2);
      if (std::isfinite(target)) {
        const double tx[2] = {xlo, xhi}, ty[2] = {target, target};
        plcol0(3);
        pllsty(2);
        plwidth(2.0);
        plline(2, tx, ty);
        pllsty(1);
        plwidth(1.0);
      }
      log_range(s.limit, lo, hi);
      plvpor(x0, x0 + width - 0.04, 0.09, 0.44);
      plwind(xlo, xhi, lo, hi);
      plcol0(1);
      plbox("bclnstg", 0, 0, "bclnstvg", 0, 0);
      pllab(xlabel, fmt::format("limit [{}]", limit_unit == "1" ? "factor - 1" : limit_unit).c_str(),
            fmt::format("{} detection limit (90% power)", effect).c_str());
      draw(s.x, s.limit, 4);
    }
    plend();
  }
  std::error_code ec;
  if (!std::filesystem::exists(tmp, ec) || std::filesystem::file_size(tmp, ec) == 0)
    throw std::runtime_error(fmt::format("{}: the plot could not be written", path.string()));
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw std::runtime_error(fmt::format("{}: cannot write plot: {}", path.string(), ec.message()));
}

}  // namespace lever
