// The lever-fit report (report.hpp): table, JSON "lever-fit/1", residual CSV.
#include "lever/report/report.hpp"
#include "lever/report/report_json.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <map>
#include <numbers>
#include <optional>
#include <string_view>
#include <vector>

#include <Eigen/Dense>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include "lever/errors.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

namespace {
using json = nlohmann::ordered_json;

// Symbols as the paper writes them, for the table.
const std::array<const char*, kNumParams> kSymbols = {"Theta_n0", "Psi_n0", "dTheta_n0", "dPsi_n0", "alpha_y",
                                                      "alpha_z"};

std::string json_key(int j) {
  std::string unit = param_units()[static_cast<std::size_t>(j)];
  std::replace(unit.begin(), unit.end(), '/', '_');
  return param_names()[static_cast<std::size_t>(j)] + "_" + unit;
}

/// Data minus model for a parameter set, per channel.
void residuals_of(const TwoBodyModel& model, const FitSamples& s, const Params& value, std::vector<double>& rp,
                  std::vector<double>& ry) {
  std::vector<double> mp, my, unused;
  if (s.pitch.size() > 0) model_curves(model, value, s.pitch.t_s, mp, unused);
  if (s.yaw.size() > 0) model_curves(model, value, s.yaw.t_s, unused, my);
  rp.resize(s.pitch.size());
  ry.resize(s.yaw.size());
  for (std::size_t i = 0; i < rp.size(); ++i) rp[i] = s.pitch.value_mrad[i] - mp[i];
  for (std::size_t i = 0; i < ry.size(); ++i) ry[i] = s.yaw.value_mrad[i] - my[i];
}

double rms(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0.0;
  for (double x : v) s += x * x;
  return std::sqrt(s / static_cast<double>(v.size()));
}

/// Plain JSON number or null for non-finite values (JSON has no NaN).
json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json value_sigma(double value, double sigma) { return json{{"value", num(value)}, {"sigma", num(sigma)}}; }

std::string fmt_value(double v, int j) {
  return j == kThetaRateN0 || j == kPsiRateN0 ? fmt::format("{:.1f}", v) : fmt::format("{:.4f}", v);
}
std::string fmt_sigma(double v, int j) {
  return j == kThetaRateN0 || j == kPsiRateN0 ? fmt::format("{:.2f}", v) : fmt::format("{:.4f}", v);
}
}  // namespace

std::string_view to_string(Method method) {
  switch (method) {
    case Method::kGraphical: return "graphical";
    case Method::kBoth: return "both";
    case Method::kLeastSquares: break;
  }
  return "least-squares";
}

const Params& Report::value() const { return least_squares ? least_squares->value : graphical->value; }
const Params& Report::sigma() const { return least_squares ? least_squares->sigma : graphical->sigma; }
const Matrix6& Report::covariance() const {
  return least_squares ? least_squares->covariance : graphical->covariance;
}

const Mallaunch& Report::mallaunch() const {
  return least_squares_mallaunch ? *least_squares_mallaunch : *graphical_mallaunch;
}

Report make_report(const ReportContext& context, std::shared_ptr<const TwoBodyModel> model, FitSamples samples,
                   std::optional<FitResult> least_squares, std::optional<GraphicalResult> graphical) {
  if (!least_squares && !graphical) throw std::invalid_argument("make_report: no estimate");
  if (!model) throw std::invalid_argument("make_report: no model");
  Report r;
  r.context = context;
  r.model = std::move(model);
  r.samples = std::move(samples);
  r.least_squares = std::move(least_squares);
  r.graphical = std::move(graphical);
  const Eigen::Matrix2d rate_map = misalignment_rate_map(*r.model);
  if (r.least_squares) {
    r.least_squares_mallaunch = lever::mallaunch(*r.model, r.least_squares->value, r.least_squares->covariance, rate_map);
  }
  if (r.graphical) {
    r.graphical_mallaunch = lever::mallaunch(*r.model, r.graphical->value, r.graphical->covariance, rate_map);
  }
  if (context.dropped_before_eog > 0) {
    r.warnings.push_back(fmt::format("{} sample(s) before t_eog were dropped (--drop-before-eog)",
                                     context.dropped_before_eog));
  }
  for (const auto& k : context.unknown_metadata) r.warnings.push_back(fmt::format("unknown metadata key '{}' (kept)", k));
  if (!r.least_squares && (context.pitch_noise_mrad || context.yaw_noise_mrad)) {
    r.warnings.push_back("the graphical method estimates its own (pooled) noise: the given channel noise is not used");
  }
  if (r.least_squares) {
    for (const auto& w : r.least_squares->warnings) r.warnings.push_back("least squares: " + w);
  }
  if (r.graphical) {
    for (const auto& w : r.graphical->warnings) r.warnings.push_back("graphical: " + w);
  }
  const Mallaunch& m = r.mallaunch();
  if (m.exceeds_goal()) {
    r.warnings.push_back(fmt::format("vibration-induced mallaunch rate {:.1f} mrad/s exceeds the {:.0f} mrad/s goal",
                                     m.magnitude_mrad_s, m.goal_mrad_s));
  }
  return r;
}

Report make_report(const ReportContext& context, const TwoBodyModel& model, FitSamples samples,
                   std::optional<FitResult> least_squares, std::optional<GraphicalResult> graphical) {
  return make_report(context, std::make_shared<const TwoBodyModel>(model), std::move(samples),
                     std::move(least_squares), std::move(graphical));
}

// ---------------------------------------------------------------------------------------
// Table

namespace {
void append_mallaunch(std::string& out, const Mallaunch& m, const char* label) {
  auto it = std::back_inserter(out);
  fmt::format_to(it, "  {:<26} omega'_20 = {:8.1f} +- {:5.1f}   omega'_30 = {:8.1f} +- {:5.1f}  mrad/s\n", label,
                 m.rate_pitch_mrad_s, m.sigma_pitch_mrad_s, m.rate_yaw_mrad_s, m.sigma_yaw_mrad_s);
  const double ratio = m.magnitude_mrad_s / m.goal_mrad_s;
  fmt::format_to(it, "  {:<26} |omega'|  = {:8.1f} +- {:5.1f} mrad/s   ({:.1f} x the {:.0f} mrad/s goal: {})\n", "",
                 m.magnitude_mrad_s, m.sigma_mrad_s, ratio, m.goal_mrad_s,
                 m.magnitude_mrad_s > m.goal_mrad_s ? "EXCEEDS" : "within");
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
  fmt::format_to(it,
                 "  whiteness: Ljung-Box Q = {:.2f} on {} lags, p = {:.3f} -> residuals {}; headline sigma = {}\n",
                 f.ljung_box_q, f.ljung_box_dof, f.ljung_box_p, f.coloured_headline ? "NOT white" : "white",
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
    residuals_of(model, report.samples, g.value, rp, ry);
    fmt::format_to(it, "  residual RMS of the two-body curve: pitch {:.4f} mrad, yaw {:.4f} mrad\n", rms(rp), rms(ry));
  }
  out += "\n";
}

void table_mallaunch(std::string& out, const Report& report) {
  const TwoBodyModel& model = *report.model;
  const Rocket& rocket = model.rocket();
  const DerivedQuantities q = derive(rocket);
  auto it = std::back_inserter(out);
  out += "Mallaunch rate due to vibration: omega' = C (dTheta_n0, dPsi_n0)\n";
  fmt::format_to(it, "  C = {:.4f} (precession share of the EOG state; the paper's printed formula gives {:.4f})\n",
                 model.c_factor(), model.c_factor_paper_formula());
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
  if (!report.warnings.empty()) {
    out += "\nWarnings\n";
    for (const auto& w : report.warnings) fmt::format_to(std::back_inserter(out), "  - {}\n", w);
  }
  return out;
}

// ---------------------------------------------------------------------------------------
// JSON

namespace {
json estimates_json(const Params& value, const Params& sigma, const std::array<bool, kNumParams>& fixed,
                    double interval_factor, const Params* sigma_white, const Params* sigma_coloured) {
  json e = json::object();
  for (int j = 0; j < kNumParams; ++j) {
    const auto js = static_cast<std::size_t>(j);
    json v = value_sigma(value(j), sigma(j));
    v["unit"] = param_units()[js];
    v["fixed"] = fixed[js];
    v["ci95"] = json::array({num(value(j) - interval_factor * sigma(j)), num(value(j) + interval_factor * sigma(j))});
    if (sigma_white) v["sigma_white"] = num((*sigma_white)(j));
    if (sigma_coloured) v["sigma_coloured"] = num((*sigma_coloured)(j));
    e[json_key(j)] = v;
  }
  return e;
}

json matrix_json(const Matrix6& m) {
  json rows = json::array();
  for (int a = 0; a < kNumParams; ++a) {
    json row = json::array();
    for (int b = 0; b < kNumParams; ++b) row.push_back(num(m(a, b)));
    rows.push_back(row);
  }
  return rows;
}

json mallaunch_json(const Mallaunch& m) {
  return json{{"c_factor", num(m.c_factor)},
              {"c_factor_paper_formula", num(m.c_factor_paper)},
              {"rate_mrad_s", value_sigma(m.magnitude_mrad_s, m.sigma_mrad_s)},
              {"pitch_rate_mrad_s", value_sigma(m.rate_pitch_mrad_s, m.sigma_pitch_mrad_s)},
              {"yaw_rate_mrad_s", value_sigma(m.rate_yaw_mrad_s, m.sigma_yaw_mrad_s)},
              {"goal_mrad_s", m.goal_mrad_s},
              {"exceeds_goal", m.magnitude_mrad_s > m.goal_mrad_s},
              {"misalignment_rate_mrad_s", value_sigma(m.misalignment_mrad_s, m.misalignment_sigma_mrad_s)},
              {"misalignment_pitch_rate_mrad_s", num(m.misalignment_pitch_mrad_s)},
              {"misalignment_yaw_rate_mrad_s", num(m.misalignment_yaw_mrad_s)}};
}

json correlation_json(const Matrix6& corr) {
  json names = json::array();
  for (const auto& n : param_names()) names.push_back(n);
  return json{{"names", names}, {"matrix", matrix_json(corr)}};
}

Matrix6 correlation_of(const Matrix6& cov) {
  Matrix6 c = Matrix6::Identity();
  for (int a = 0; a < kNumParams; ++a) {
    for (int b = 0; b < kNumParams; ++b) {
      const double d = std::sqrt(cov(a, a) * cov(b, b));
      if (a != b) c(a, b) = d > 0.0 ? cov(a, b) / d : 0.0;
    }
  }
  return c;
}

json graphical_json(const TwoBodyModel& model, const FitSamples& s, const GraphicalResult& g, const Mallaunch& m) {
  std::vector<double> rp, ry;
  residuals_of(model, s, g.value, rp, ry);
  json readings = json::object();
  for (const Reading& r : g.readings) readings[r.name] = json{{"value", num(r.value)}, {"sigma", num(r.sigma)}, {"unit", r.unit}};
  return json{{"estimates", estimates_json(g.value, g.sigma, g.fixed, 1.959963984540054, nullptr, nullptr)},
              {"correlations", correlation_json(correlation_of(g.covariance))},
              {"readings", readings},
              {"eog_reading", g.eog_reading == EogReading::kCurve ? "curve" : "local-line"},
              {"curve_terms", g.n_curve_terms},
              {"curve_rms_mrad", num(g.curve_rms_mrad)},
              {"noise_mrad", num(g.noise_mrad)},
              {"residuals", json{{"pitch_rms_mrad", num(rms(rp))}, {"yaw_rms_mrad", num(rms(ry))}}},
              {"mallaunch", mallaunch_json(m)}};
}
}  // namespace

namespace {

json input_json(const Report& report) {
  const ReportContext& c = report.context;
  return json{{"path", c.input_path},
              {"flight", c.flight},
              {"t_eog_ms", num(c.t_eog_ms)},
              {"t_max_ms", c.t_max_ms ? num(*c.t_max_ms) : json(nullptr)},
              {"pitch_samples", report.samples.pitch.size()},
              {"yaw_samples", report.samples.yaw.size()},
              {"dropped_before_eog", c.dropped_before_eog},
              {"unknown_metadata", c.unknown_metadata}};
}

json rocket_json(const Report& report) {
  const ReportContext& c = report.context;
  const TwoBodyModel& model = *report.model;
  const Rocket& rocket = model.rocket();
  const DerivedQuantities q = derive(rocket);
  json modes = json::array();
  for (const Mode& m : model.modes()) {
    modes.push_back(json{{"kind", m.kind},
                         {"body_frequency_hz", num(m.body_frequency_hz)},
                         {"inertial_frequency_hz", num(m.inertial_frequency_hz)},
                         {"damping_ratio", num(m.damping_ratio)}});
  }
  return json{{"name", rocket.name},
              {"source", c.rocket_source},
              {"k1", num(q.k1)},
              {"k2", num(q.k2)},
              {"I_T_kg_m2", num(q.I_T_kg_m2)},
              {"I_A_kg_m2", num(q.I_A_kg_m2)},
              {"l_C_m", num(q.l_C_m)},
              {"spin_rate_rad_s", num(rocket.spin_rate_rad_s)},
              {"thrust_N", num(rocket.thrust_N)},
              {"modes", modes}};
}

/// The primary estimate's keys when it is the least-squares fit.
void put_least_squares(json& j, const FitResult& f, const ReportContext& c) {
  j["estimates"] = estimates_json(f.value, f.sigma, f.fixed, f.interval_factor, &f.sigma_white, &f.sigma_coloured);
  j["sigma_basis"] = std::string(f.sigma_basis());
  j["interval_factor"] = num(f.interval_factor);
  j["correlations"] = correlation_json(f.correlation);
  j["covariance"] = matrix_json(f.covariance);
  auto channel = [](const ChannelFit& ch) {
    return json{{"samples", ch.n},
                {"rms_mrad", num(ch.rms_mrad)},
                {"noise_mrad", num(ch.noise_mrad)},
                {"noise_source", std::string(to_string(ch.noise_source))},
                {"ljung_box_q", num(ch.ljung_box_q)},
                {"ljung_box_lags", ch.ljung_box_lags},
                {"coloured_lags", ch.coloured_lags},
                {"acf", ch.acf}};
  };
  j["residuals"] = json{{"pitch_rms_mrad", num(f.pitch.rms_mrad)},
                        {"yaw_rms_mrad", num(f.yaw.rms_mrad)},
                        {"pitch_noise_mrad", num(f.pitch.noise_mrad)},
                        {"yaw_noise_mrad", num(f.yaw.noise_mrad)},
                        {"chi2", num(f.chi2)},
                        {"dof", f.dof},
                        {"variance_factor", num(f.variance_factor)},
                        {"ljung_box", json{{"q", num(f.ljung_box_q)},
                                           {"dof", f.ljung_box_dof},
                                           {"p_value", num(f.ljung_box_p)},
                                           {"white", !f.coloured_headline}}},
                        {"pitch", channel(f.pitch)},
                        {"yaw", channel(f.yaw)}};
  j["fit"] = json{{"loss", c.loss.str()},
                  {"n_samples", f.n_samples},
                  {"n_free", f.n_free},
                  {"iterations", f.iterations},
                  {"condition_number", num(f.condition_number)},
                  {"covariance_algorithm", f.covariance_algorithm}};
}

/// The primary estimate's keys when only the graphical method ran.
void put_graphical_primary(json& j, const Report& report) {
  const TwoBodyModel& model = *report.model;
  std::vector<double> rp, ry;
  const GraphicalResult& g = *report.graphical;
  residuals_of(model, report.samples, g.value, rp, ry);
  j["estimates"] = estimates_json(g.value, g.sigma, g.fixed, 1.959963984540054, nullptr, nullptr);
  j["sigma_basis"] = "graphical";
  j["interval_factor"] = 1.959963984540054;
  j["correlations"] = correlation_json(correlation_of(g.covariance));
  j["covariance"] = matrix_json(g.covariance);
  j["residuals"] = json{{"pitch_rms_mrad", num(rms(rp))},
                        {"yaw_rms_mrad", num(rms(ry))},
                        {"pitch_noise_mrad", num(g.noise_mrad)},
                        {"yaw_noise_mrad", num(g.noise_mrad)}};
}

}  // namespace

json to_json(const Report& report) {
  json j;
  j["schema"] = "lever-fit/1";
  j["input"] = input_json(report);
  j["rocket"] = rocket_json(report);
  j["method"] = std::string(to_string(report.context.method));
  if (report.least_squares) {
    put_least_squares(j, *report.least_squares, report.context);
  } else {
    put_graphical_primary(j, report);
  }
  j["mallaunch"] = mallaunch_json(report.mallaunch());
  if (report.graphical) {
    j["graphical"] = graphical_json(*report.model, report.samples, *report.graphical, *report.graphical_mallaunch);
  }
  j["warnings"] = report.warnings;
  return j;
}

// ---------------------------------------------------------------------------------------
// JSON text, written directly (issue 12): the same bytes as to_json(report).dump(2) (the
// `--json` command) or .dump(-1) (a batch result line) without building the nlohmann tree
// (which cost ~60 us a flight in allocations). Numbers go through nlohmann's own double
// formatting (detail::to_chars, the one dump() uses), strings through the same escaping; a
// string that is not valid UTF-8 (dump() throws for it, or replaces it) falls back to the tree
// so that the error or the replacement stays nlohmann's. tests/test_report.cpp compares both.

namespace {

struct NotUtf8 {};

/// The report's parameter keys ("theta_n0_mrad", ...), built once: every report writes them.
const std::array<std::string, kNumParams>& json_keys() {
  static const std::array<std::string, kNumParams> keys = [] {
    std::array<std::string, kNumParams> k;
    for (int j = 0; j < kNumParams; ++j) k[static_cast<std::size_t>(j)] = json_key(j);
    return k;
  }();
  return keys;
}

/// JSON text in dump(2)'s layout ("{", newline, two spaces per level, `"key": `, ",\n" between
/// members, empty containers as {} and []) or, not pretty, dump(-1)'s (no whitespace at all).
class JsonText {
 public:
  JsonText(std::string& out, bool pretty) : out_(out), pretty_(pretty) {}

  void begin_object() { open('{'); }
  void end_object() { close('}'); }
  void begin_array() { open('['); }
  void end_array() { close(']'); }

  /// A key that is one of this file's own identifiers (ASCII letters, digits, '_'): written
  /// without the escaping scan, which was a tenth of the text's cost. tests/test_report.cpp
  /// compares every key with dump()'s.
  JsonText& key(std::string_view k) {
    item();
    out_ += '"';
    out_ += k;
    out_ += pretty_ ? std::string_view("\": ") : std::string_view("\":");
    after_key_ = true;
    return *this;
  }
  /// A key from elsewhere, escaped as a string.
  JsonText& any_key(std::string_view k) {
    item();
    string_literal(k);
    out_ += pretty_ ? std::string_view(": ") : std::string_view(":");
    after_key_ = true;
    return *this;
  }
  void null() {
    item();
    out_ += "null";
  }
  void boolean(bool b) {
    item();
    out_ += b ? "true" : "false";
  }
  void number(double v) {
    item();
    if (!std::isfinite(v)) {
      out_ += "null";
      return;
    }
    std::array<char, 64> buf{};
    char* end = nlohmann::detail::to_chars(buf.data(), buf.data() + buf.size(), v);
    out_.append(buf.data(), end);
  }
  void integer(long long v) {
    item();
    const fmt::format_int text(v);
    out_.append(text.data(), text.size());
  }
  void unsigned_integer(unsigned long long v) {
    item();
    const fmt::format_int text(v);
    out_.append(text.data(), text.size());
  }
  void string(std::string_view s) {
    item();
    string_literal(s);
  }
  void optional_number(const std::optional<double>& v) { v ? number(*v) : null(); }

  template <typename Range>
  void strings(const Range& v) {
    begin_array();
    for (const auto& s : v) string(s);
    end_array();
  }
  void numbers(const std::vector<double>& v) {
    begin_array();
    for (double x : v) number(x);
    end_array();
  }

 private:
  void open(char c) {
    item();
    out_ += c;
    // The report's own nesting is at most 5 deep; deeper would be a bug in this file.
    if (depth_ == empty_.size()) throw std::logic_error("JsonText: nesting too deep");
    empty_[depth_++] = true;
  }
  void close(char c) {
    const bool empty = empty_[--depth_];
    if (!empty && pretty_) {
      out_ += '\n';
      out_.append(2 * depth_, ' ');
    }
    out_ += c;
  }
  /// Before a value or a key: nothing after a key, else the separator (and the indentation).
  void item() {
    if (after_key_) {
      after_key_ = false;
      return;
    }
    if (depth_ == 0) return;  // the root
    bool& first = empty_[depth_ - 1];
    if (pretty_) {
      out_ += first ? std::string_view("\n") : std::string_view(",\n");
      out_.append(2 * depth_, ' ');
    } else if (!first) {
      out_ += ',';
    }
    first = false;
  }
  /// nlohmann's escaping with ensure_ascii = false: ", \ and the control characters.
  void string_literal(std::string_view s) {
    out_ += '"';
    // Keys, units and most paths are printable ASCII: copied as they are.
    const bool plain = std::all_of(s.begin(), s.end(), [](char ch) {
      const auto c = static_cast<unsigned char>(ch);
      return c >= 0x20 && c < 0x80 && c != '"' && c != '\\';
    });
    if (plain) {
      out_ += s;
    } else {
      escaped(s);
    }
    out_ += '"';
  }
  void escaped(std::string_view s) {
    check_utf8(s);
    for (const char ch : s) {
      const auto c = static_cast<unsigned char>(ch);
      switch (c) {
        case '"': out_ += "\\\""; break;
        case '\\': out_ += "\\\\"; break;
        case '\b': out_ += "\\b"; break;
        case '\f': out_ += "\\f"; break;
        case '\n': out_ += "\\n"; break;
        case '\r': out_ += "\\r"; break;
        case '\t': out_ += "\\t"; break;
        default:
          if (c <= 0x1F) {
            out_ += fmt::format("\\u{:04x}", static_cast<unsigned>(c));
          } else {
            out_ += ch;
          }
      }
    }
  }
  /// RFC 3629 UTF-8 (no overlong forms, no surrogates, at most U+10FFFF), as nlohmann decodes.
  static void check_utf8(std::string_view s) {
    std::size_t i = 0;
    const std::size_t n = s.size();
    while (i < n) {
      const auto c = static_cast<unsigned char>(s[i]);
      if (c < 0x80) {
        ++i;
        continue;
      }
      int len = 0;
      unsigned lo = 0x80, hi = 0xBF;  // range of the second byte
      if (c >= 0xC2 && c <= 0xDF) {
        len = 2;
      } else if (c >= 0xE0 && c <= 0xEF) {
        len = 3;
        if (c == 0xE0) lo = 0xA0;
        if (c == 0xED) hi = 0x9F;
      } else if (c >= 0xF0 && c <= 0xF4) {
        len = 4;
        if (c == 0xF0) lo = 0x90;
        if (c == 0xF4) hi = 0x8F;
      } else {
        throw NotUtf8{};
      }
      if (i + static_cast<std::size_t>(len) > n) throw NotUtf8{};
      const auto c1 = static_cast<unsigned char>(s[i + 1]);
      if (c1 < lo || c1 > hi) throw NotUtf8{};
      for (int k = 2; k < len; ++k) {
        const auto ck = static_cast<unsigned char>(s[i + static_cast<std::size_t>(k)]);
        if (ck < 0x80 || ck > 0xBF) throw NotUtf8{};
      }
      i += static_cast<std::size_t>(len);
    }
  }

  std::string& out_;
  bool pretty_;
  std::array<bool, 8> empty_{};  // per open container: nothing written in it yet
  std::size_t depth_ = 0;
  bool after_key_ = false;
};

void value_sigma_text(JsonText& w, double value, double sigma) {
  w.begin_object();
  w.key("value").number(value);
  w.key("sigma").number(sigma);
  w.end_object();
}

void estimates_text(JsonText& w, const Params& value, const Params& sigma, const std::array<bool, kNumParams>& fixed,
                    double interval_factor, const Params* sigma_white, const Params* sigma_coloured) {
  w.begin_object();
  for (int j = 0; j < kNumParams; ++j) {
    const auto js = static_cast<std::size_t>(j);
    w.key(json_keys()[js]).begin_object();
    w.key("value").number(value(j));
    w.key("sigma").number(sigma(j));
    w.key("unit").string(param_units()[js]);
    w.key("fixed").boolean(fixed[js]);
    w.key("ci95").begin_array();
    w.number(value(j) - interval_factor * sigma(j));
    w.number(value(j) + interval_factor * sigma(j));
    w.end_array();
    if (sigma_white) w.key("sigma_white").number((*sigma_white)(j));
    if (sigma_coloured) w.key("sigma_coloured").number((*sigma_coloured)(j));
    w.end_object();
  }
  w.end_object();
}

void matrix_text(JsonText& w, const Matrix6& m) {
  w.begin_array();
  for (int a = 0; a < kNumParams; ++a) {
    w.begin_array();
    for (int b = 0; b < kNumParams; ++b) w.number(m(a, b));
    w.end_array();
  }
  w.end_array();
}

void correlation_text(JsonText& w, const Matrix6& corr) {
  w.begin_object();
  w.key("names").strings(param_names());
  w.key("matrix");
  matrix_text(w, corr);
  w.end_object();
}

void mallaunch_text(JsonText& w, const Mallaunch& m) {
  w.begin_object();
  w.key("c_factor").number(m.c_factor);
  w.key("c_factor_paper_formula").number(m.c_factor_paper);
  w.key("rate_mrad_s");
  value_sigma_text(w, m.magnitude_mrad_s, m.sigma_mrad_s);
  w.key("pitch_rate_mrad_s");
  value_sigma_text(w, m.rate_pitch_mrad_s, m.sigma_pitch_mrad_s);
  w.key("yaw_rate_mrad_s");
  value_sigma_text(w, m.rate_yaw_mrad_s, m.sigma_yaw_mrad_s);
  w.key("goal_mrad_s").number(m.goal_mrad_s);
  w.key("exceeds_goal").boolean(m.magnitude_mrad_s > m.goal_mrad_s);
  w.key("misalignment_rate_mrad_s");
  value_sigma_text(w, m.misalignment_mrad_s, m.misalignment_sigma_mrad_s);
  w.key("misalignment_pitch_rate_mrad_s").number(m.misalignment_pitch_mrad_s);
  w.key("misalignment_yaw_rate_mrad_s").number(m.misalignment_yaw_mrad_s);
  w.end_object();
}

void input_text(JsonText& w, const Report& report) {
  const ReportContext& c = report.context;
  w.begin_object();
  w.key("path").string(c.input_path);
  w.key("flight").string(c.flight);
  w.key("t_eog_ms").number(c.t_eog_ms);
  w.key("t_max_ms").optional_number(c.t_max_ms);
  w.key("pitch_samples").unsigned_integer(report.samples.pitch.size());
  w.key("yaw_samples").unsigned_integer(report.samples.yaw.size());
  w.key("dropped_before_eog").integer(c.dropped_before_eog);
  w.key("unknown_metadata").strings(c.unknown_metadata);
  w.end_object();
}

void rocket_text(JsonText& w, const Report& report, const std::string* description) {
  const ReportContext& c = report.context;
  const TwoBodyModel& model = *report.model;
  const Rocket& rocket = model.rocket();
  const DerivedQuantities q = derive(rocket);
  w.begin_object();
  w.key("name").string(rocket.name);
  w.key("source").string(c.rocket_source);
  w.key("k1").number(q.k1);
  w.key("k2").number(q.k2);
  w.key("I_T_kg_m2").number(q.I_T_kg_m2);
  w.key("I_A_kg_m2").number(q.I_A_kg_m2);
  w.key("l_C_m").number(q.l_C_m);
  w.key("spin_rate_rad_s").number(rocket.spin_rate_rad_s);
  w.key("thrust_N").number(rocket.thrust_N);
  w.key("modes").begin_array();
  for (const Mode& m : model.modes()) {
    w.begin_object();
    w.key("kind").string(m.kind);
    w.key("body_frequency_hz").number(m.body_frequency_hz);
    w.key("inertial_frequency_hz").number(m.inertial_frequency_hz);
    w.key("damping_ratio").number(m.damping_ratio);
    w.end_object();
  }
  w.end_array();
  if (description) w.key("description").string(*description);
  w.end_object();
}

void channel_text(JsonText& w, const ChannelFit& ch) {
  w.begin_object();
  w.key("samples").integer(ch.n);
  w.key("rms_mrad").number(ch.rms_mrad);
  w.key("noise_mrad").number(ch.noise_mrad);
  w.key("noise_source").string(to_string(ch.noise_source));
  w.key("ljung_box_q").number(ch.ljung_box_q);
  w.key("ljung_box_lags").integer(ch.ljung_box_lags);
  w.key("coloured_lags").integer(ch.coloured_lags);
  w.key("acf").numbers(ch.acf);
  w.end_object();
}

void least_squares_text(JsonText& w, const FitResult& f, const ReportContext& c) {
  w.key("estimates");
  estimates_text(w, f.value, f.sigma, f.fixed, f.interval_factor, &f.sigma_white, &f.sigma_coloured);
  w.key("sigma_basis").string(f.sigma_basis());
  w.key("interval_factor").number(f.interval_factor);
  w.key("correlations");
  correlation_text(w, f.correlation);
  w.key("covariance");
  matrix_text(w, f.covariance);
  w.key("residuals").begin_object();
  w.key("pitch_rms_mrad").number(f.pitch.rms_mrad);
  w.key("yaw_rms_mrad").number(f.yaw.rms_mrad);
  w.key("pitch_noise_mrad").number(f.pitch.noise_mrad);
  w.key("yaw_noise_mrad").number(f.yaw.noise_mrad);
  w.key("chi2").number(f.chi2);
  w.key("dof").integer(f.dof);
  w.key("variance_factor").number(f.variance_factor);
  w.key("ljung_box").begin_object();
  w.key("q").number(f.ljung_box_q);
  w.key("dof").integer(f.ljung_box_dof);
  w.key("p_value").number(f.ljung_box_p);
  w.key("white").boolean(!f.coloured_headline);
  w.end_object();
  w.key("pitch");
  channel_text(w, f.pitch);
  w.key("yaw");
  channel_text(w, f.yaw);
  w.end_object();
  w.key("fit").begin_object();
  w.key("loss").string(c.loss.str());
  w.key("n_samples").integer(f.n_samples);
  w.key("n_free").integer(f.n_free);
  w.key("iterations").integer(f.iterations);
  w.key("condition_number").number(f.condition_number);
  w.key("covariance_algorithm").string(f.covariance_algorithm);
  w.end_object();
}

void graphical_primary_text(JsonText& w, const Report& report) {
  const GraphicalResult& g = *report.graphical;
  std::vector<double> rp, ry;
  residuals_of(*report.model, report.samples, g.value, rp, ry);
  w.key("estimates");
  estimates_text(w, g.value, g.sigma, g.fixed, 1.959963984540054, nullptr, nullptr);
  w.key("sigma_basis").string("graphical");
  w.key("interval_factor").number(1.959963984540054);
  w.key("correlations");
  correlation_text(w, correlation_of(g.covariance));
  w.key("covariance");
  matrix_text(w, g.covariance);
  w.key("residuals").begin_object();
  w.key("pitch_rms_mrad").number(rms(rp));
  w.key("yaw_rms_mrad").number(rms(ry));
  w.key("pitch_noise_mrad").number(g.noise_mrad);
  w.key("yaw_noise_mrad").number(g.noise_mrad);
  w.end_object();
}

void graphical_text(JsonText& w, const Report& report) {
  const GraphicalResult& g = *report.graphical;
  std::vector<double> rp, ry;
  residuals_of(*report.model, report.samples, g.value, rp, ry);
  w.begin_object();
  w.key("estimates");
  estimates_text(w, g.value, g.sigma, g.fixed, 1.959963984540054, nullptr, nullptr);
  w.key("correlations");
  correlation_text(w, correlation_of(g.covariance));
  w.key("readings").begin_object();
  for (const Reading& r : g.readings) {
    w.any_key(r.name).begin_object();
    w.key("value").number(r.value);
    w.key("sigma").number(r.sigma);
    w.key("unit").string(r.unit);
    w.end_object();
  }
  w.end_object();
  w.key("eog_reading").string(g.eog_reading == EogReading::kCurve ? "curve" : "local-line");
  w.key("curve_terms").integer(g.n_curve_terms);
  w.key("curve_rms_mrad").number(g.curve_rms_mrad);
  w.key("noise_mrad").number(g.noise_mrad);
  w.key("residuals").begin_object();
  w.key("pitch_rms_mrad").number(rms(rp));
  w.key("yaw_rms_mrad").number(rms(ry));
  w.end_object();
  w.key("mallaunch");
  mallaunch_text(w, *report.graphical_mallaunch);
  w.end_object();
}

/// The report object in `w`'s layout (no trailing newline).
void report_text(JsonText& w, const Report& report, const std::string* rocket_description) {
  w.begin_object();
  w.key("schema").string("lever-fit/1");
  w.key("input");
  input_text(w, report);
  w.key("rocket");
  rocket_text(w, report, rocket_description);
  w.key("method").string(to_string(report.context.method));
  if (report.least_squares) {
    least_squares_text(w, *report.least_squares, report.context);
  } else {
    graphical_primary_text(w, report);
  }
  w.key("mallaunch");
  mallaunch_text(w, report.mallaunch());
  if (report.graphical) {
    w.key("graphical");
    graphical_text(w, report);
  }
  w.key("warnings").strings(report.warnings);
  w.end_object();
}

}  // namespace

std::string json_text(const Report& report, const std::string* rocket_description) {
  try {
    std::string out;
    out.reserve(12 * 1024);
    JsonText w(out, true);
    report_text(w, report, rocket_description);
    out += '\n';
    return out;
  } catch (const NotUtf8&) {
    json j = to_json(report);
    if (rocket_description) j["rocket"]["description"] = *rocket_description;
    return j.dump(2) + "\n";  // throws nlohmann's type_error for the invalid string
  }
}

void append_json_line(std::string& out, const Report& report) {
  const std::size_t start = out.size();
  try {
    JsonText w(out, false);
    report_text(w, report, nullptr);
  } catch (const NotUtf8&) {
    out.resize(start);
    out += to_json(report).dump(-1, ' ', false, json::error_handler_t::replace);
  }
}

std::string json_line(const Report& report) {
  std::string out;
  out.reserve(6 * 1024);
  append_json_line(out, report);
  return out;
}

// ---------------------------------------------------------------------------------------
// Residual CSV

std::string residuals_csv(const Report& report) {
  const FitSamples& s = report.samples;
  std::vector<double> rp, ry;
  if (report.least_squares) {
    rp = report.least_squares->pitch.residual_mrad;
    ry = report.least_squares->yaw.residual_mrad;
  } else {
    residuals_of(*report.model, s, report.graphical->value, rp, ry);
  }
  // Union of instants on the file's clock; both channels are in increasing time order.
  std::map<double, std::pair<std::optional<double>, std::optional<double>>> rows;
  for (std::size_t i = 0; i < s.pitch.size(); ++i) rows[s.pitch.time_ms[i]].first = rp[i];
  for (std::size_t i = 0; i < s.yaw.size(); ++i) rows[s.yaw.time_ms[i]].second = ry[i];
  std::string out;
  auto it = std::back_inserter(out);
  fmt::format_to(it, "# lever-fit residuals: data minus model ({})\n",
                 report.least_squares ? "least squares" : "graphical method");
  fmt::format_to(it, "# input: {}\n", report.context.input_path);
  fmt::format_to(it, "# t_eog_ms: {}\n", s.t_eog_ms);
  out += "time_ms,pitch_residual_mrad,yaw_residual_mrad\n";
  for (const auto& [t, v] : rows) {
    fmt::format_to(it, "{:.6f},{},{}\n", t, v.first ? fmt::format("{:.6f}", *v.first) : std::string(),
                   v.second ? fmt::format("{:.6f}", *v.second) : std::string());
  }
  return out;
}

}  // namespace lever
