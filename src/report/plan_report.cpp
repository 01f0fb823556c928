// The text and JSON views of a plan (plan_report.hpp).
#include "lever/report/plan_report.hpp"

#include <cmath>

#include <fmt/format.h>

#include "lever/estimation/mallaunch.hpp"
#include "lever/model/effects.hpp"
#include "lever/report/diagnosis_report.hpp"

namespace lever {

namespace {

const char* quantity_key(PlanSweep::Quantity q) { return q == PlanSweep::Quantity::kRate ? "rate_hz" : "t_end_ms"; }
const char* quantity_unit(PlanSweep::Quantity q) { return q == PlanSweep::Quantity::kRate ? "Hz" : "ms"; }

}  // namespace

namespace {

std::string limit_phrase(const DetectionLimit& l) {
  if (std::isnan(l.value)) return fmt::format("{}: no detection limit ({})", l.effect_name, l.note);
  if (!l.finite()) return fmt::format("{}: not detectable ({})", l.effect_name, l.note);
  if (l.unit == "1")
    return fmt::format("{}: an error of {} below {:.3g}% would not be seen", l.effect_name, l.parameter,
                       100.0 * l.value);
  return fmt::format("{}: {} below {:.3g} {} would not be seen", l.effect_name, l.parameter, l.value, l.unit);
}

std::string sampling_text(const PlanResult& plan) {
  const PlanRequest& r = plan.request;
  const PlanPoint& p = plan.point;
  const std::string counts = fmt::format("{} pitch + {} yaw samples", p.pitch_samples, p.yaw_samples);
  if (r.pitch_times_ms)
    return fmt::format("instants of {} up to {:.1f} ms ({})", r.times_source, p.t_end_ms, counts);
  return fmt::format("uniform {:g} Hz over 0..{:g} ms ({})", p.rate_hz, r.t_end_ms.value_or(kPlanDefaultTEnd_ms),
                     counts);
}

}  // namespace

std::string format_plan(const PlanResult& plan) {
  const PlanRequest& r = plan.request;
  const PlanPoint& p = plan.point;
  std::string out = fmt::format("lever-fit plan: rocket {}, {}, noise {:g} mrad per sample\n\n", r.rocket_name,
                                sampling_text(plan), r.noise_mrad);
  out += "Assumed EOG state (display units)\n ";
  for (int j = 0; j < kNumParams; ++j)
    out += fmt::format(" {} = {:g} {}", param_names()[static_cast<std::size_t>(j)], r.eog_display(j),
                       param_units()[static_cast<std::size_t>(j)]);
  out += "\n\nPredicted 1-sigma (Cramer-Rao, white noise)\n";
  const ExtendedModel base(r.rocket, {});
  for (int j = 0; j < kNumParams; ++j)
    out += fmt::format("  {:<22} {:>10.4g} {}\n", base.params()[static_cast<std::size_t>(j)].name, p.sigma(j),
                       param_units()[static_cast<std::size_t>(j)]);
  out += fmt::format("  {:<22} {:>10.4g} mrad/s   (|omega'| = {:.1f} mrad/s at the assumed state, C = {:.4f};\n",
                     "mallaunch_rate_mrad_s", p.mallaunch_sigma_mrad_s, p.mallaunch_mrad_s, p.c_factor);
  out += fmt::format("  {:<22} {:>10}          docs/goal.md)\n", "", "");
  out += fmt::format("  goal {:g} mrad/s at {:g}% confidence: a flight at the assumed state is decided ({}) with "
                     "probability {:.3f}\n  (sigma {:.4g} mrad/s per component); deciding it with probability {:g} needs "
                     "sigma <= {:.4g} mrad/s\n",
                     p.goal.goal_mrad_s, 100.0 * p.goal.confidence,
                     p.mallaunch_mrad_s <= p.goal.goal_mrad_s ? "meets" : "exceeds", p.goal_decision_probability,
                     p.rate_component_sigma_mrad_s, kGoalPlanPower, p.goal_sigma_needed_mrad_s);
  if (p.rocket_uncertainty) {
    const RocketUncertainty& u = *p.rocket_uncertainty;
    out += fmt::format("\nWith the rocket file's tolerances (docs/tolerances.md): sigma(|omega'|) data {:.4g}, "
                       "rocket {:.4g}, combined {:.4g} mrad/s; dominant: {}\n",
                       u.rate_sigma_data_mrad_s, u.rate_sigma_rocket_mrad_s, u.rate_sigma_combined_mrad_s, u.dominant);
    out += rocket_sigma_method_text(u) + "\n";
    for (const FactorEffect& e : u.factors)
      out += fmt::format("  {:<26} tolerance {:>6.2f}%  share {:>8.4g} mrad/s\n", e.name, 100.0 * e.tolerance,
                         e.rate_sigma_mrad_s);
  }
  out += "\nCorrelations\n  ";
  for (int j = 0; j < kNumParams; ++j) out += fmt::format("{:>14}", param_names()[static_cast<std::size_t>(j)]);
  out += "\n";
  for (int a = 0; a < kNumParams; ++a) {
    out += fmt::format("  {:<14}", param_names()[static_cast<std::size_t>(a)]);
    for (int b = 0; b < kNumParams; ++b) out += fmt::format("{:>14.3f}", p.correlation(a, b));
    out += "\n";
  }
  out += fmt::format("\nDetection limits (power {:g}; diagnose's rule: F-test at {:g} / {} candidates and a lower BIC)\n",
                     r.criterion.power, r.criterion.significance, r.criterion.candidates);
  for (const DetectionLimit& l : p.limits) out += "  " + limit_phrase(l) + "\n";
  if (!plan.sweep.empty()) {
    const std::string eff = effect_info(r.sweep_effect).name;
    const auto& params = effect_info(r.sweep_effect).params;
    const std::string unit = params.empty() ? "" : (params.front().unit == "1" ? "(factor - 1)" : params.front().unit);
    out += fmt::format("\nSweep (log-spaced; detection limit of {})\n", eff);
    out += fmt::format("  {:>12} {:>9} {:>22} {:>18}\n", "quantity", "samples", "sigma |omega'| mrad/s",
                       "limit " + unit);
    for (const PlanSweepRow& row : plan.sweep)
      out += fmt::format("  {:>9.4g} {:<2} {:>9} {:>22.4g} {:>18.4g}\n", row.value, quantity_unit(row.quantity),
                         row.samples, row.mallaunch_sigma_mrad_s, row.detection_limit);
  }
  if (r.target_sigma_mrad_s) {
    out += fmt::format("\nTarget sigma(|omega'|) <= {:g} mrad/s\n", *r.target_sigma_mrad_s);
    if (plan.target.empty())
      out += fmt::format("  this plan: {} ({:.4g} mrad/s); give --sweep to search for the cheapest setting\n",
                         p.mallaunch_sigma_mrad_s <= *r.target_sigma_mrad_s ? "reached" : "NOT reached",
                         p.mallaunch_sigma_mrad_s);
    for (const PlanTargetAnswer& a : plan.target) {
      if (a.value)
        out += fmt::format("  lowest {} reaching it: {:.4g} {} ({} samples, sigma {:.4g} mrad/s)\n",
                           quantity_key(a.quantity), *a.value, quantity_unit(a.quantity), a.samples,
                           a.mallaunch_sigma_mrad_s);
      else
        out += fmt::format("  {}: not reached within the swept range\n", quantity_key(a.quantity));
    }
  }
  return out;
}

namespace {

nlohmann::ordered_json number_or_null(double v) {
  return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr);
}

}  // namespace

nlohmann::ordered_json plan_json(const PlanResult& plan) {
  using json = nlohmann::ordered_json;
  const PlanRequest& r = plan.request;
  const PlanPoint& p = plan.point;
  const ExtendedModel base(r.rocket, {});
  json j;
  j["schema"] = "lever-fit-plan/1";
  j["rocket"] = r.rocket_name;
  json s = {{"kind", r.pitch_times_ms ? "instants" : "uniform"}};
  if (r.pitch_times_ms) s["source"] = r.times_source;
  else s["rate_hz"] = p.rate_hz;
  s["t_end_ms"] = p.t_end_ms;
  s["pitch_samples"] = p.pitch_samples;
  s["yaw_samples"] = p.yaw_samples;
  j["sampling"] = s;
  j["noise_mrad"] = r.noise_mrad;
  json eog = json::object(), sigma = json::object();
  for (int k = 0; k < kNumParams; ++k) {
    eog[base.params()[static_cast<std::size_t>(k)].name] = r.eog_display(k);
    sigma[base.params()[static_cast<std::size_t>(k)].name] = p.sigma(k);
  }
  sigma["mallaunch_rate_mrad_s"] = p.mallaunch_sigma_mrad_s;
  j["eog"] = eog;
  j["sigma"] = sigma;
  if (p.rocket_uncertainty) {
    const RocketUncertainty& u = *p.rocket_uncertainty;
    json factors = json::array();
    for (const FactorEffect& e : u.factors)
      factors.push_back({{"name", e.name}, {"tolerance", e.tolerance}, {"rate_sigma_mrad_s", e.rate_sigma_mrad_s}});
    j["rocket_uncertainty"] = {{"rate_mrad_s",
                                {{"sigma_data", u.rate_sigma_data_mrad_s},
                                 {"sigma_rocket", u.rate_sigma_rocket_mrad_s},
                                 {"sigma_combined", u.rate_sigma_combined_mrad_s},
                                 {"sigma_rocket_linearised", u.rate_sigma_rocket_linearised_mrad_s},
                                 {"tangent_miss", u.tangent_miss_mrad_s}}},
                               {"method", rocket_sigma_method_name(u.method)},
                               {"draws", u.draws},
                               {"dominant", u.dominant},
                               {"factors", factors}};
  }
  json corr = json::array();
  for (int a = 0; a < kNumParams; ++a) {
    json row = json::array();
    for (int b = 0; b < kNumParams; ++b) row.push_back(p.correlation(a, b));
    corr.push_back(row);
  }
  j["correlation"] = corr;
  j["mallaunch"] = {{"rate_mrad_s", p.mallaunch_mrad_s},
                    {"c_factor", p.c_factor},
                    {"goal",
                     {{"mrad_s", p.goal.goal_mrad_s},
                      {"confidence", p.goal.confidence},
                      {"component_sigma_mrad_s", p.rate_component_sigma_mrad_s},
                      {"decision_probability", p.goal_decision_probability},
                      {"power", kGoalPlanPower},
                      {"sigma_needed_mrad_s", p.goal_sigma_needed_mrad_s}}}};
  j["detection"] = {{"power", r.criterion.power}, {"significance", r.criterion.significance},
                    {"candidates", r.criterion.candidates}};
  j["detection_limits"] = detection_limits_json(p.limits);
  if (!plan.sweep.empty()) {
    json rows = json::array();
    for (const PlanSweepRow& row : plan.sweep)
      rows.push_back({{"quantity", quantity_key(row.quantity)}, {"value", row.value}, {"samples", row.samples},
                      {"mallaunch_sigma_mrad_s", row.mallaunch_sigma_mrad_s},
                      {"detection_limit", {{"effect", effect_info(r.sweep_effect).name},
                                           {"value", number_or_null(row.detection_limit)}}}});
    j["sweep"] = rows;
  }
  if (r.target_sigma_mrad_s) {
    json t = {{"sigma_mrad_s", *r.target_sigma_mrad_s},
              {"reached_by_plan", p.mallaunch_sigma_mrad_s <= *r.target_sigma_mrad_s}};
    json answers = json::array();
    for (const PlanTargetAnswer& a : plan.target)
      answers.push_back({{"quantity", quantity_key(a.quantity)},
                         {"value", a.value ? json(*a.value) : json(nullptr)},
                         {"samples", a.samples},
                         {"mallaunch_sigma_mrad_s", a.mallaunch_sigma_mrad_s}});
    t["cheapest"] = answers;
    j["target"] = t;
  }
  return j;
}

}  // namespace lever
