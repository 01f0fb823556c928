// Views of a pool (pool_report.hpp).
#include "lever/pool/pool_report.hpp"

#include <fmt/format.h>

#include "lever/report/plot_factors.hpp"

namespace lever {

namespace {

std::string csv_cell(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (const char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

}  // namespace

nlohmann::ordered_json pool_json(const PoolResult& r) {
  using json = nlohmann::ordered_json;
  json j;
  j["schema"] = "lever-fit-pool/1";
  j["rocket"] = {{"name", r.rocket.name}, {"source", r.rocket_source}};
  j["flights_pooled"] = r.flights.size();
  j["flights_failed"] = r.failed.size();
  json shared = json::object();
  std::vector<std::string> names;
  for (const PoolShared& s : r.shared) {
    shared[s.name] = {{"value", s.value}, {"sigma", s.sigma}, {"prior_sigma", s.prior_sigma}};
    names.push_back(s.name);
  }
  j["shared"] = shared;
  j["per_flight"] = r.per_flight;
  json matrix = json::array();
  for (Eigen::Index a = 0; a < r.correlation.rows(); ++a) {
    json row = json::array();
    for (Eigen::Index b = 0; b < r.correlation.cols(); ++b) row.push_back(r.correlation(a, b));
    matrix.push_back(row);
  }
  j["correlation"] = {{"names", names}, {"matrix", matrix}};
  j["homogeneity"] = {{"chi2", r.homogeneity_chi2},     {"dof", r.homogeneity_dof},
                      {"p_value", r.homogeneity_p},     {"flag_chi2", r.flag_chi2},
                      {"flights", r.odd_flights}};
  j["solver"] = {{"linear_solver", r.linear_solver},
                 {"outer_iterations", r.outer_iterations},
                 {"iterations", r.solver_iterations}};
  {
    const PoolLargeMotion& lm = r.large_motion;
    json estimated = json::object(), shift = json::object();
    for (std::size_t k = 0; k < r.shared.size() && static_cast<Eigen::Index>(k) < lm.shift_sigma.size(); ++k) {
      estimated[r.shared[k].name] = lm.estimated_shift_sigma(static_cast<Eigen::Index>(k));
      shift[r.shared[k].name] = lm.shift_sigma(static_cast<Eigen::Index>(k));
    }
    j["large_motion"] = {{"mode", large_motion_mode_name(lm.mode)},
                         {"flights_checked", lm.flights_checked},
                         {"defect_chi2", lm.defect_chi2},
                         {"estimated_shift_sigma", estimated},
                         {"applied", lm.applied},
                         {"shift_sigma", shift}};
  }
  json failed = json::array();
  for (const auto& [path, error] : r.failed) failed.push_back({{"path", path}, {"error", error}});
  j["failed"] = failed;
  return j;
}

namespace {

std::string large_motion_text(const PoolResult& r) {
  const PoolLargeMotion& lm = r.large_motion;
  if (lm.mode == LargeMotionMode::kOff) return "  large motion: not checked (--large-motion off)";
  const auto largest = [](const Eigen::VectorXd& v) { return v.size() > 0 ? v.cwiseAbs().maxCoeff() : 0.0; };
  if (lm.applied)
    return fmt::format("  large motion: every flight fitted to its data less the nonlinear simulation's departure from the "
                       "closed form;\n  that moved the shared factors by up to {:.2f} sigma ({} flight(s) checked first: "
                       "{:.2f} estimated)",
                       largest(lm.shift_sigma), lm.flights_checked, largest(lm.estimated_shift_sigma));
  return fmt::format("  large motion: the closed form's own error would move the shared factors by {:.2g} sigma at most "
                     "(from {} flight(s)): not corrected",
                     largest(lm.estimated_shift_sigma), lm.flights_checked);
}

}  // namespace

std::string pool_csv(const PoolResult& r) {
  std::string out = "path,samples,pitch_noise_mrad,yaw_noise_mrad,rms_whitened";
  for (const PoolShared& s : r.shared) out += fmt::format(",{0}_own,{0}_own_sigma", s.name);
  for (const std::string& p : r.per_flight_params) out += fmt::format(",{0},{0}_sigma", p);
  out += ",chi2,odd,nominal_rate_mrad_s,pooled_rate_mrad_s,error\n";
  for (const PoolFlight& f : r.flights) {
    out += fmt::format("{},{},{},{},{}", csv_cell(f.path), f.samples, f.pitch_noise_mrad, f.yaw_noise_mrad, f.rms_mrad);
    for (Eigen::Index k = 0; k < f.own.size(); ++k) out += fmt::format(",{},{}", f.own(k), f.own_sigma(k));
    for (Eigen::Index k = 0; k < f.effect.size(); ++k) out += fmt::format(",{},{}", f.effect(k), f.effect_sigma(k));
    out += fmt::format(",{},{},{},{},\n", f.chi2, f.odd ? 1 : 0, f.nominal_rate_mrad_s, f.pooled_rate_mrad_s);
  }
  for (const auto& [path, error] : r.failed) {
    out += csv_cell(path) + ",,,,";
    for (std::size_t k = 0; k < r.shared.size() + r.per_flight_params.size(); ++k) out += ",,";
    out += ",,,," + csv_cell(error) + "\n";
  }
  return out;
}

std::string format_pool(const PoolResult& r) {
  std::string out = fmt::format("lever-fit pool: {} flights of {} ({}), {} failed\n", r.flights.size(), r.rocket.name,
                                r.rocket_source, r.failed.size());
  out += fmt::format("  solver: Ceres {}, {} relinearisation(s), {} iterations\n\n", r.linear_solver, r.outer_iterations,
                     r.solver_iterations);
  out += "Shared factors (on the rocket file's values)\n";
  for (const PoolShared& s : r.shared) {
    out += fmt::format("  {:<26} {:.6f} +- {:.6f}", s.name, s.value, s.sigma);
    if (s.prior_sigma > 0.0) out += fmt::format("   (prior 1 +- {:g})", s.prior_sigma);
    out += "\n";
  }
  if (!r.per_flight.empty()) {
    out += fmt::format("  per-flight effects: {} (each flight's values in flights.csv)\n", fmt::join(r.per_flight, ", "));
  }
  out += large_motion_text(r) + "\n";
  if (r.shared.size() > 1) {
    out += "  correlation\n";
    for (Eigen::Index a = 0; a < r.correlation.rows(); ++a) {
      out += "   ";
      for (Eigen::Index b = 0; b < r.correlation.cols(); ++b) out += fmt::format(" {:8.4f}", r.correlation(a, b));
      out += "\n";
    }
  }
  out += fmt::format("\nHomogeneity: chi2 = {:.1f} on {} dof, p = {:.3g}: {}\n", r.homogeneity_chi2, r.homogeneity_dof,
                     r.homogeneity_p, r.homogeneity_p < 0.01 ? "the flights DISAGREE on the shared value" : "consistent");
  if (!r.odd_flights.empty()) {
    out += fmt::format("  {} flight(s) disagree (chi2 > {:.1f}, family-wise 1%):\n", r.odd_flights.size(), r.flag_chi2);
    for (const std::string& p : r.odd_flights) out += "    " + p + "\n";
  }
  for (const auto& [path, error] : r.failed) out += fmt::format("  skipped: {}\n", error);
  return out;
}

void write_pool_plot(const std::filesystem::path& path, const PoolResult& r) {
  FactorFigure fig;
  fig.title = fmt::format("lever-fit pool — {} — {} flights", r.rocket.name, r.flights.size());
  fig.lines.push_back(fmt::format("homogeneity chi2 = {:.1f} on {} dof, p = {:.3g}; {} flight(s) named (chi2 > {:.1f})",
                                  r.homogeneity_chi2, r.homogeneity_dof, r.homogeneity_p, r.odd_flights.size(),
                                  r.flag_chi2));
  if (!r.per_flight.empty()) fig.lines.push_back(fmt::format("per-flight effects: {}", fmt::join(r.per_flight, ", ")));
  for (std::size_t k = 0; k < r.shared.size(); ++k) {
    FactorEstimates f;
    f.name = r.shared[k].name;
    f.pooled = r.shared[k].value;
    f.pooled_sigma = r.shared[k].sigma;
    for (const PoolFlight& pf : r.flights) {
      f.own.push_back(pf.own(static_cast<Eigen::Index>(k)));
      f.own_sigma.push_back(pf.own_sigma(static_cast<Eigen::Index>(k)));
    }
    fig.factors.push_back(std::move(f));
  }
  for (const PoolFlight& pf : r.flights) fig.odd.push_back(pf.odd);
  write_factor_plot(path, fig);
}

}  // namespace lever
