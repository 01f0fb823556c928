// The terminal table of a report (format_table, report.hpp).
#include <array>
#include <iterator>
#include <numbers>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "lever/estimation/stats.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/goal_text.hpp"
#include "lever/report/whiteness_text.hpp"
#include "lever/report/quality_report.hpp"
#include "lever/report/report.hpp"
#include "report_residuals.hpp"

namespace lever {

namespace {
// Symbols as the paper writes them, for the table.
const std::array<const char*, kNumParams> kSymbols = {"Theta_n0", "Psi_n0", "dTheta_n0", "dPsi_n0", "alpha_y",
                                                      "alpha_z"};

std::string fmt_value(double v, int j) {
  return j == kThetaRateN0 || j == kPsiRateN0 ? fmt::format("{:.1f}", v) : fmt::format("{:.4f}", v);
}
std::string fmt_sigma(double v, int j) {
  return j == kThetaRateN0 || j == kPsiRateN0 ? fmt::format("{:.2f}", v) : fmt::format("{:.4f}", v);
}

void append_mallaunch(std::string& out, const Mallaunch& m, const char* label) {
  auto it = std::back_inserter(out);
  fmt::format_to(it, "  {:<26} omega'_20 = {:8.1f} +- {:5.1f}   omega'_30 = {:8.1f} +- {:5.1f}  mrad/s\n", label,
                 m.rate_pitch_mrad_s, m.sigma_pitch_mrad_s, m.rate_yaw_mrad_s, m.sigma_yaw_mrad_s);
  fmt::format_to(it, "  {:<26} |omega'|  = {:8.1f} +- {:5.1f} mrad/s\n", "", m.magnitude_mrad_s, m.sigma_mrad_s);
  fmt::format_to(it, "  {:<26} goal: {}\n", "", goal_sentence(m.goal));
  fmt::format_to(it,
                 "  {:<26} misalignment alone: mean rate {:.1f} +- {:.1f} mrad/s (pitch {:+.1f}, yaw {:+.1f}), "
                 "for context\n",
                 "", m.misalignment_mrad_s, m.misalignment_sigma_mrad_s, m.misalignment_pitch_mrad_s,
                 m.misalignment_yaw_mrad_s);
}

std::string window_text(const ReportContext& c) {
  return c.t_max_ms ? fmt::format("t - t_eog <= {} ms", *c.t_max_ms) : std::string("whole record");
}

void table_header(std::string& out, const Report& report) {
  const ReportContext& c = report.context;
  const Rocket& rocket = report.model->rocket();
  auto it = std::back_inserter(out);
  const bool both = report.least_squares && report.graphical;
  const char* title = both ? "least squares and graphical method"
                      : report.least_squares ? "least-squares fit"
                                             : "graphical method";
  fmt::format_to(it, "lever-fit: two-body model, {}\n", title);
  fmt::format_to(it, "  input    {}{}\n", c.input_path, c.flight.empty() ? "" : fmt::format("  (flight {})", c.flight));
  fmt::format_to(it, "  samples  {} pitch + {} yaw, t_eog = {} ms, window: {}\n", report.samples.pitch.size(),
                 report.samples.yaw.size(), c.t_eog_ms, window_text(c));
  fmt::format_to(it, "  rocket   {} ({})\n", rocket.name, c.rocket_source);
  if (report.least_squares) {
    const FitResult& f = *report.least_squares;
    auto noise_text = [](const ChannelFit& ch) {
      return ch.n == 0 ? std::string("-") : fmt::format("{:.4f} mrad {}", ch.noise_mrad, to_string(ch.noise_source));
    };
    fmt::format_to(it, "  fit      loss {}, noise pitch {}, yaw {}; {} samples, {} free parameters, {} dof\n",
                   c.loss.str(), noise_text(f.pitch), noise_text(f.yaw), f.n_samples, f.n_free, f.dof);
  }
  out += "\n";
}

void table_estimates(std::string& out, const FitResult& f, bool both) {
  auto it = std::back_inserter(out);
  const bool t_dist = f.interval_factor > 1.96 + 1e-6;
  fmt::format_to(it, "Estimates{}  (1-sigma: {}; 95% interval = estimate +- {:.3f} sigma{})\n",
                 both ? " (least squares)" : "", f.sigma_basis(), f.interval_factor,
                 t_dist ? fmt::format(", Student t with {} dof", f.dof) : std::string(", normal"));
  fmt::format_to(it, "  {:<10} {:<14} {:<7} {:>10} {:>10} {:>23}   {:>10} {:>10}\n", "symbol", "name", "unit",
                 "estimate", "1-sigma", "95% interval", "white", "coloured");
  for (int j = 0; j < kNumParams; ++j) {
    const auto js = static_cast<std::size_t>(j);
    if (f.fixed[js]) {
      fmt::format_to(it, "  {:<10} {:<14} {:<7} {:>10} {:>10} {:>23}\n", kSymbols[js], param_names()[js],
                     param_units()[js], fmt_value(f.value(j), j), "fixed", "");
      continue;
    }
    const double h = f.interval_factor * f.sigma(j);
    fmt::format_to(it, "  {:<10} {:<14} {:<7} {:>10} {:>10} {:>23}   {:>10} {:>10}\n", kSymbols[js], param_names()[js],
                   param_units()[js], fmt_value(f.value(j), j), fmt_sigma(f.sigma(j), j),
                   fmt::format("[{}, {}]", fmt_value(f.value(j) - h, j), fmt_value(f.value(j) + h, j)),
                   fmt_sigma(f.sigma_white(j), j), fmt_sigma(f.sigma_coloured(j), j));
  }
  fmt::format_to(it, "  whiteness: {}; headline sigma = {}\n",
                 whiteness_text(f.ljung_box_q, f.ljung_box_dof, f.ljung_box_p, f.whiteness_level),
                 f.coloured_headline ? "coloured-corrected (Morelli-Klein), floored at white"
                                     : "white (Ceres covariance)");
  out += "\n";
}

void table_residuals(std::string& out, const FitResult& f) {
  auto it = std::back_inserter(out);
  out += "Residuals (data minus model)\n";
  fmt::format_to(it, "  {:<7} {:>7} {:>11} {:>12} {:<10} {:>8} {:>10}\n", "channel", "samples", "RMS mrad",
                 "noise mrad", "(source)", "LB Q", "acf lag 1");
  for (const auto* ch : {&f.pitch, &f.yaw}) {
    const char* name = ch == &f.pitch ? "pitch" : "yaw";
    if (ch->n == 0) {
      fmt::format_to(it, "  {:<7} {:>7}\n", name, 0);
      continue;
    }
    fmt::format_to(it, "  {:<7} {:>7} {:>11.4f} {:>12.4f} {:<10} {:>8.2f} {:>10}\n", name, ch->n, ch->rms_mrad,
                   ch->noise_mrad, fmt::format("({})", to_string(ch->noise_source)), ch->ljung_box_q,
                   ch->acf.size() > 1 ? fmt::format("{:+.3f}", ch->acf[1]) : std::string("-"));
  }
  fmt::format_to(it, "  chi2 = {:.2f} for {} dof (variance factor {:.3f}); condition number of scaled J'J {:.3g}; "
                 "{} solver iterations\n",
                 f.chi2, f.dof, f.variance_factor, f.condition_number, f.iterations);
  out += "\n";
}

void table_correlations(std::string& out, const FitResult& f) {
  auto it = std::back_inserter(out);
  out += "Correlations\n";
  fmt::format_to(it, "  {:<10}", "");
  for (int j = 0; j < kNumParams; ++j) fmt::format_to(it, " {:>9}", kSymbols[static_cast<std::size_t>(j)]);
  out += "\n";
  for (int a = 0; a < kNumParams; ++a) {
    fmt::format_to(it, "  {:<10}", kSymbols[static_cast<std::size_t>(a)]);
    for (int b = 0; b < kNumParams; ++b) {
      if (b > a) {
        out += "          ";
      } else if (f.fixed[static_cast<std::size_t>(a)] || f.fixed[static_cast<std::size_t>(b)]) {
        fmt::format_to(it, " {:>9}", "-");
      } else {
        fmt::format_to(it, " {:>9.3f}", f.correlation(a, b));
      }
    }
    out += "\n";
  }
  out += "\n";
}

/// The graphical method's readings, then its comparison with least squares or its estimates.
void table_graphical(std::string& out, const Report& report) {
  const TwoBodyModel& model = *report.model;
  auto it = std::back_inserter(out);
  const bool both = report.least_squares && report.graphical;
  const GraphicalResult& g = *report.graphical;
  out += "Graphical method: readings off the fitted curves (mean a + b t + c t^2 per channel + bending + spin "
         "wobble)\n";
  for (const Reading& r : g.readings) {
    fmt::format_to(it, "  {:<18} {:>10.4g} +- {:<9.3g} {}\n", r.name, r.value, r.sigma, r.unit);
  }
  fmt::format_to(it, "  curve fit: {} terms, RMS {:.4f} mrad, noise {:.4f} mrad; EOG values read from {}\n",
                 g.n_curve_terms, g.curve_rms_mrad, g.noise_mrad,
                 g.eog_reading == EogReading::kCurve ? "the fitted curve" : "a local straight line");
  out += "\n";
  if (both) {
    const FitResult& f = *report.least_squares;
    out += "Comparison (as in the seed paper, Figs. 8 and 9)\n";
    fmt::format_to(it, "  {:<10} {:<7} {:>22} {:>22} {:>10}\n", "symbol", "unit", "least squares +- 1s",
                   "graphical +- 1s", "diff/s_g");
    for (int j = 0; j < kNumParams; ++j) {
      const auto js = static_cast<std::size_t>(j);
      const double d = g.sigma(j) > 0.0 ? (g.value(j) - f.value(j)) / g.sigma(j) : 0.0;
      fmt::format_to(it, "  {:<10} {:<7} {:>22} {:>22} {:>10.2f}\n", kSymbols[js], param_units()[js],
                     fmt::format("{} +- {}", fmt_value(f.value(j), j), fmt_sigma(f.sigma(j), j)),
                     fmt::format("{} +- {}", fmt_value(g.value(j), j), fmt_sigma(g.sigma(j), j)), d);
    }
  } else {
    fmt::format_to(it, "Estimates (graphical; 1-sigma from the readings' noise)\n");
    fmt::format_to(it, "  {:<10} {:<14} {:<7} {:>10} {:>10}\n", "symbol", "name", "unit", "estimate", "1-sigma");
    for (int j = 0; j < kNumParams; ++j) {
      const auto js = static_cast<std::size_t>(j);
      fmt::format_to(it, "  {:<10} {:<14} {:<7} {:>10} {:>10}\n", kSymbols[js], param_names()[js], param_units()[js],
                     fmt_value(g.value(j), j), g.fixed[js] ? std::string("fixed") : fmt_sigma(g.sigma(j), j));
    }
    std::vector<double> rp, ry;
    detail::residuals_of(model, report.samples, g.value, rp, ry);
    fmt::format_to(it, "  residual RMS of the two-body curve: pitch {:.4f} mrad, yaw {:.4f} mrad\n",
                   stats::rms(rp), stats::rms(ry));
  }
  out += "\n";
}

void table_mallaunch(std::string& out, const Report& report) {
  const TwoBodyModel& model = *report.model;
  const Rocket& rocket = model.rocket();
  const DerivedQuantities q = derive(rocket);
  auto it = std::back_inserter(out);
  out += "Mallaunch rate due to vibration: omega' = H_perp / I_T at EOG = C (dTheta_n0, dPsi_n0) + the angles' share\n";
  fmt::format_to(it,
                 "  C = {:.5f} (momentum at EOG; the precession share while the bending lasts is {:.5f}, the paper's "
                 "printed formula gives {:.4f})\n",
                 model.momentum_c_factor(), model.precession_share(), model.c_factor_paper_formula());
  fmt::format_to(it, "  inputs: k1 = {:.4f}, k2 = {:.4f}, I_T = {:.3f} kg m^2, I_A = {:.4f} kg m^2, spin {:.2f} rad/s "
                 "({:.2f} Hz)\n",
                 q.k1, q.k2, q.I_T_kg_m2, q.I_A_kg_m2, rocket.spin_rate_rad_s,
                 rocket.spin_rate_rad_s / (2.0 * std::numbers::pi));
  if (report.least_squares) {
    append_mallaunch(out, *report.least_squares_mallaunch, "least squares:");
  }
  if (report.graphical) {
    append_mallaunch(out, *report.graphical_mallaunch, "graphical:");
  }
}

/// The rocket's tolerances in the sigmas: shown only when the rocket file gave some.
void table_rocket_uncertainty(std::string& out, const RocketUncertainty& u) {
  if (u.factors.empty()) return;
  auto it = std::back_inserter(out);
  out += "\nRocket tolerances (relative 1-sigma of the rocket file; docs/tolerances.md)\n";
  fmt::format_to(it, "  |omega'| sigma: data {:.2f}, rocket {:.2f}, combined {:.2f} mrad/s; dominant: {}\n",
                 u.rate_sigma_data_mrad_s, u.rate_sigma_rocket_mrad_s, u.rate_sigma_combined_mrad_s, u.dominant);
  out += rocket_sigma_method_text(u) + "\n";
  fmt::format_to(it, "  {:<26} {:>10} {:>16} {:>14}\n", "factor", "tolerance", "d|omega'|/dF", "first order");
  for (const FactorEffect& e : u.factors) {
    fmt::format_to(it, "  {:<26} {:>9.2f}% {:>16.1f} {:>14.2f}\n", e.name, 100.0 * e.tolerance, e.d_magnitude_mrad_s,
                   e.rate_sigma_mrad_s);
  }
  fmt::format_to(it, "  {:<26} {:>12} {:>12} {:>12}\n", "estimate sigma", "data", "rocket", "combined");
  for (int j = 0; j < kNumParams; ++j) {
    const auto js = static_cast<std::size_t>(j);
    fmt::format_to(it, "  {:<26} {:>12} {:>12} {:>12}\n", param_names()[js] + " (" + param_units()[js] + ")",
                   fmt_sigma(u.sigma_data(j), j), fmt_sigma(u.sigma_rocket(j), j), fmt_sigma(u.sigma_combined(j), j));
  }
}

/// The held-out prediction check (estimation/validation.hpp).
void table_validation(std::string& out, const Validation& v) {
  auto it = std::back_inserter(out);
  fmt::format_to(it, "\nHeld-out prediction (fitted to t - t_eog < {:g} ms, predicting the {} samples from there on)\n",
                 v.after_ms, v.n);
  fmt::format_to(it, "  prediction RMS {:.4f} mrad = {:.2f} x the noise {:.4f} mrad (a correct model: {:.2f} on average)\n",
                 v.rms_mrad, v.ratio, v.noise_mrad, v.expected_ratio);
}

}  // namespace

std::string format_table(const Report& report) {
  std::string out;
  table_header(out, report);
  if (report.least_squares) {
    const bool both = report.graphical.has_value();
    table_estimates(out, *report.least_squares, both);
    table_residuals(out, *report.least_squares);
    table_correlations(out, *report.least_squares);
  }
  if (report.graphical) table_graphical(out, report);
  table_mallaunch(out, report);
  if (report.rocket_uncertainty) table_rocket_uncertainty(out, *report.rocket_uncertainty);
  if (report.validation) table_validation(out, *report.validation);
  if (!report.data_quality.findings.empty()) {
    out += '\n';
    out += format_data_quality(report.data_quality);
  }
  if (!report.warnings.empty()) {
    out += "\nWarnings\n";
    for (const auto& w : report.warnings) fmt::format_to(std::back_inserter(out), "  - {}\n", w);
  }
  return out;
}

}  // namespace lever
