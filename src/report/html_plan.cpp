// The page of a plan (report/html.hpp, docs/html.md): the views of one PlanResult, the numbers
// of its --json view (plan_json) with the rounding of its text.
#include <fmt/format.h>

#include <cmath>
#include <iterator>
#include <string>

#include "lever/estimation/mallaunch.hpp"
#include "lever/model/effects.hpp"
#include "lever/report/html.hpp"
#include "lever/report/plan_report.hpp"

namespace lever {

namespace {
using html::escape;
using html::number;

const char* quantity_name(PlanSweep::Quantity q) {
  return q == PlanSweep::Quantity::kRate ? "frame rate Hz" : "t_end ms";
}

void sweep_table(std::string& out, const PlanResult& plan) {
  auto it = std::back_inserter(out);
  const auto& params = effect_info(plan.request.sweep_effect).params;
  const std::string unit = params.empty() ? "" : (params.front().unit == "1" ? "factor − 1" : params.front().unit);
  fmt::format_to(it,
                 "<h2>Sweep</h2>\n<table>\n<tr><th>quantity</th><th class=\"n\">value</th><th class=\"n\">samples</th>"
                 "<th class=\"n\">σ(|ω′|) mrad/s</th><th class=\"n\">{} limit {}</th></tr>\n",
                 escape(effect_info(plan.request.sweep_effect).name), escape(unit));
  for (std::size_t i = 0; i < plan.sweep.size(); ++i) {
    const PlanSweepRow& row = plan.sweep[i];
    const std::string k = fmt::format("sweep.{}", i);
    fmt::format_to(
        it,
        "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td "
        "class=\"n\">{}</td></tr>\n",
        quantity_name(row.quantity), number(row.value, fmt::format("{:.4g}", row.value), k + ".value"), row.samples,
        number(row.mallaunch_sigma_mrad_s, fmt::format("{:.4g}", row.mallaunch_sigma_mrad_s),
               k + ".mallaunch_sigma_mrad_s"),
        std::isfinite(row.detection_limit)
            ? number(row.detection_limit, fmt::format("{:.4g}", row.detection_limit), k + ".detection_limit.value")
            : std::string("not detectable"));
  }
  out += "</table>\n";
}

void target_block(std::string& out, const PlanResult& plan) {
  const PlanRequest& r = plan.request;
  if (!r.target_sigma_mrad_s) return;
  auto it = std::back_inserter(out);
  fmt::format_to(it, "<h2>Target σ(|ω′|) ≤ {:g} mrad/s</h2>\n<ul>\n", *r.target_sigma_mrad_s);
  if (plan.target.empty())
    fmt::format_to(it, "<li>this plan: {}</li>\n",
                   plan.point.mallaunch_sigma_mrad_s <= *r.target_sigma_mrad_s ? "reached" : "NOT reached");
  for (std::size_t i = 0; i < plan.target.size(); ++i) {
    const PlanTargetAnswer& a = plan.target[i];
    if (a.value)
      fmt::format_to(it, "<li>lowest {} reaching it: {} ({} samples, σ {:.4g} mrad/s)</li>\n",
                     quantity_name(a.quantity),
                     number(*a.value, fmt::format("{:.4g}", *a.value), fmt::format("target.cheapest.{}.value", i)),
                     a.samples, a.mallaunch_sigma_mrad_s);
    else
      fmt::format_to(it, "<li>{}: not reached within the swept range</li>\n", quantity_name(a.quantity));
  }
  out += "</ul>\n";
}

}  // namespace

std::string plan_html(const PlanResult& plan) {
  const PlanRequest& r = plan.request;
  const PlanPoint& p = plan.point;
  const ExtendedModel base(r.rocket, {});
  std::string body = fmt::format("<h1>lever-fit plan: rocket {}</h1>\n", escape(r.rocket_name));
  auto it = std::back_inserter(body);
  const std::string sampling =
      r.pitch_times_ms
          ? fmt::format("instants of {} up to {:.1f} ms", escape(r.times_source), p.t_end_ms)
          : fmt::format("uniform {:g} Hz over 0..{:g} ms", p.rate_hz, r.t_end_ms.value_or(kPlanDefaultTEnd_ms));
  fmt::format_to(
      it,
      "<p class=\"headline\">σ(|ω′|) = {} mrad/s predicted (Cramér-Rao) for |ω′| = {} mrad/s at the assumed "
      "state; a flight there meets or exceeds the {} mrad/s goal at {:g}% confidence with probability {} (σ ≤ {} "
      "mrad/s per component decides it with probability {:g}; docs/goal.md)</p>\n",
      number(p.mallaunch_sigma_mrad_s, fmt::format("{:.4g}", p.mallaunch_sigma_mrad_s), "sigma.mallaunch_rate_mrad_s"),
      number(p.mallaunch_mrad_s, fmt::format("{:.1f}", p.mallaunch_mrad_s), "mallaunch.rate_mrad_s"),
      number(p.goal.goal_mrad_s, fmt::format("{:g}", p.goal.goal_mrad_s), "mallaunch.goal.mrad_s"), 100.0 * p.goal.confidence,
      number(p.goal_decision_probability, fmt::format("{:.3f}", p.goal_decision_probability),
             "mallaunch.goal.decision_probability"),
      number(p.goal_sigma_needed_mrad_s, fmt::format("{:.4g}", p.goal_sigma_needed_mrad_s), "mallaunch.goal.sigma_needed_mrad_s"),
      kGoalPlanPower);
  fmt::format_to(
      it,
      "<dl class=\"meta\"><dt>sampling</dt><dd>{} ({} pitch + {} yaw samples)</dd><dt>noise</dt><dd>{:g} mrad "
      "per sample</dd><dt>C</dt><dd>{:.4f}</dd><dt>made by</dt><dd>{} (JSON schema lever-fit-plan/1)</dd></dl>\n",
      sampling, p.pitch_samples, p.yaw_samples, r.noise_mrad, p.c_factor, escape(html::generator()));
  body +=
      "<h2>Predicted 1σ (Cramér-Rao, white noise)</h2>\n<table>\n<tr><th>parameter</th><th class=\"n\">assumed</th>"
      "<th class=\"n\">1σ</th><th>unit</th></tr>\n";
  for (int j = 0; j < kNumParams; ++j) {
    const std::string name = base.params()[static_cast<std::size_t>(j)].name;
    fmt::format_to(it, "<tr><td>{}</td><td class=\"n\">{:g}</td><td class=\"n\">{}</td><td>{}</td></tr>\n",
                   escape(name), r.eog_display(j),
                   number(p.sigma(j), fmt::format("{:.4g}", p.sigma(j)), "sigma." + name),
                   escape(param_units()[static_cast<std::size_t>(j)]));
  }
  body += "</table>\n<h2>Correlations</h2>\n<table>\n<tr><th></th>";
  for (int j = 0; j < kNumParams; ++j)
    body += "<th class=\"n\">" + escape(param_names()[static_cast<std::size_t>(j)]) + "</th>";
  body += "</tr>\n";
  for (int a = 0; a < kNumParams; ++a) {
    body += "<tr><th>" + escape(param_names()[static_cast<std::size_t>(a)]) + "</th>";
    for (int b = 0; b < kNumParams; ++b) fmt::format_to(it, "<td class=\"n\">{:.3f}</td>", p.correlation(a, b));
    body += "</tr>\n";
  }
  body += "</table>\n";
  fmt::format_to(it,
                 "<h2>Detection limits</h2>\n<p class=\"small\">power {:g}; diagnose's rule: F-test at {:g} / {} "
                 "candidates and a lower BIC</p>\n",
                 r.criterion.power, r.criterion.significance, r.criterion.candidates);
  body += html::limits_table(p.limits, "detection_limits");
  if (!plan.sweep.empty()) {
    sweep_table(body, plan);
    body += html::figure([&](const std::filesystem::path& f) { write_plan_plot(f, plan); }, "sweep",
                         "Predicted σ(|ω′|) (top, with the target line) and the detection limit (bottom) against each "
                         "swept quantity, log-log.");
  }
  target_block(body, plan);
  return html::page("lever-fit plan: " + r.rocket_name, body);
}

}  // namespace lever
