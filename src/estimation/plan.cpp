// The plan of a proposed sampling (plan.hpp); method in docs/plan.md.
#include "lever/estimation/plan.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/estimation/stats.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/model/effects.hpp"
#include "lever/model/rocket_factors.hpp"

namespace lever {

namespace {

std::vector<double> cut(const std::vector<double>& t_ms, double t_end_ms) {
  std::vector<double> out;
  for (double t : t_ms)
    if (t <= t_end_ms + 1e-9) out.push_back(t);
  return out;
}

}  // namespace

FitSamples plan_samples(const PlanRequest& r, std::optional<double> rate_hz, std::optional<double> t_end_ms) {
  if (t_end_ms && !(std::isfinite(*t_end_ms) && *t_end_ms > 0.0))
    throw ModelError(fmt::format("plan: the record must end after EOG (t_end = {} ms)", *t_end_ms));
  std::vector<double> tp, ty;
  if (r.pitch_times_ms) {
    const double end = t_end_ms.value_or(std::numeric_limits<double>::infinity());
    tp = cut(*r.pitch_times_ms, end);
    ty = cut(*r.yaw_times_ms, end);
  } else {
    const double rate = rate_hz.value_or(kPlanDefaultRate_hz);
    const double end = t_end_ms.value_or(kPlanDefaultTEnd_ms);
    if (!(std::isfinite(rate) && rate > 0.0))
      throw ModelError(fmt::format("plan: the frame rate must be positive (got {} Hz)", rate));
    const double n = std::floor(end * 1e-3 * rate + 1e-9) + 1;
    if (n > 2e6) throw ModelError(fmt::format("plan: {} Hz over {} ms is more than 2 million samples", rate, end));
    for (int i = 0; i < static_cast<int>(n); ++i) tp.push_back(i * 1e3 / rate);
    ty = tp;
  }
  if (!r.pitch) tp.clear();
  if (!r.yaw) ty.clear();
  const std::size_t total = tp.size() + ty.size();
  if (total < static_cast<std::size_t>(kNumParams) + 1)
    throw ModelError(fmt::format(
        "plan: the sampling gives {} samples, fewer than the {} parameters plus one residual degree of freedom", total,
        kNumParams));
  return make_samples(tp, std::vector<double>(tp.size(), 0.0), ty, std::vector<double>(ty.size(), 0.0));
}

namespace {

PlanPoint evaluate(const PlanRequest& r, const TwoBodyModel& model, std::optional<double> rate_hz,
                   std::optional<double> t_end_ms, const std::vector<Effect>& effects) {
  const FitSamples samples = plan_samples(r, rate_hz, t_end_ms);
  PlanPoint p;
  p.rate_hz = r.pitch_times_ms ? 0.0 : rate_hz.value_or(kPlanDefaultRate_hz);
  p.pitch_samples = static_cast<int>(samples.pitch.size());
  p.yaw_samples = static_cast<int>(samples.yaw.size());
  double last = 0.0;
  for (const auto* ch : {&samples.pitch, &samples.yaw})
    if (!ch->time_ms.empty()) last = std::max(last, ch->time_ms.back());
  p.t_end_ms = last;
  try {
    p.covariance = cramer_rao_covariance(model, samples, r.noise_mrad, r.noise_mrad);
  } catch (const FitError& e) {
    throw ModelError(fmt::format("plan: {}", e.what()));
  }
  p.sigma = p.covariance.diagonal().cwiseSqrt();
  p.correlation = stats::correlation(p.covariance, stats::CorrelationRounding::kPlan);
  const Mallaunch m = mallaunch(model, r.eog_display, p.covariance);
  p.mallaunch_mrad_s = m.magnitude_mrad_s;
  p.mallaunch_sigma_mrad_s = m.sigma_mrad_s;
  p.c_factor = m.c_factor;
  if (!effects.empty()) {
    const ExtendedModel base(r.rocket, {});
    const DetectionContext context{{}, base.neutral_theta(to_si(r.eog_display))};
    p.limits = detection_limits(r.rocket, samples, context, r.noise_mrad, effects, r.criterion);
  }
  return p;
}

/// The rocket's tolerances at the planned point: the noise-free record of the assumed state is
/// fitted (weights of the planned noise), then refitted with each toleranced factor moved,
/// exactly as a flight's fit_flight does with its data.
RocketUncertainty plan_rocket_uncertainty(const PlanRequest& r, const TwoBodyModel& model, const PlanPoint& p) {
  FitSamples samples = plan_samples(r, r.rate_hz, r.t_end_ms);
  std::vector<double> pitch, yaw;
  model_curves(model, r.eog_display, samples.pitch.t_s, pitch, yaw);
  samples.pitch.value_mrad = pitch;
  model_curves(model, r.eog_display, samples.yaw.t_s, pitch, yaw);
  samples.yaw.value_mrad = yaw;
  FitOptions options;
  options.pitch_noise_mrad = r.noise_mrad;
  options.yaw_noise_mrad = r.noise_mrad;
  // The base "fit" of a noise-free record is the assumed state itself, with the planned
  // Cramer-Rao covariance (a real fit of zero residuals would only add rounding).
  FitResult base;
  base.value = r.eog_display;
  base.covariance = p.covariance;
  base.sigma = p.sigma;
  base.pitch.noise_mrad = r.noise_mrad;
  base.yaw.noise_mrad = r.noise_mrad;
  RocketUncertainty u = propagate_tolerances(model, samples, options, base, mallaunch(model, base.value, p.covariance));
  u.sigma_data = p.sigma;
  u.rate_sigma_data_mrad_s = p.mallaunch_sigma_mrad_s;
  for (int j = 0; j < kNumParams; ++j) u.sigma_combined(j) = std::hypot(u.sigma_data(j), u.sigma_rocket(j));
  u.rate_sigma_combined_mrad_s = std::hypot(u.rate_sigma_data_mrad_s, u.rate_sigma_rocket_mrad_s);
  return u;
}

std::vector<double> log_points(const PlanSweep& s) {
  std::vector<double> v;
  for (int i = 0; i < s.points; ++i) v.push_back(s.lo * std::pow(s.hi / s.lo, i / double(s.points - 1)));
  return v;
}

PlanSweepRow sweep_row(const PlanRequest& r, const TwoBodyModel& model, PlanSweep::Quantity q, double value) {
  const bool rate = q == PlanSweep::Quantity::kRate;
  const PlanPoint p = evaluate(r, model, rate ? std::optional<double>(value) : r.rate_hz,
                               rate ? r.t_end_ms : std::optional<double>(value), {r.sweep_effect});
  return {q, value, p.pitch_samples + p.yaw_samples, p.mallaunch_sigma_mrad_s, p.limits.front().value};
}

// The lowest value of the swept quantity reaching the target: the first grid point that
// reaches it, then bisection (on a log scale) between it and the grid point before.
PlanTargetAnswer cheapest(const PlanRequest& r, const TwoBodyModel& model, const PlanSweep& s,
                          const std::vector<PlanSweepRow>& rows, double target) {
  PlanTargetAnswer a{s.quantity, std::nullopt, 0, 0.0};
  std::size_t k = 0;
  while (k < rows.size() && !(rows[k].mallaunch_sigma_mrad_s <= target)) ++k;
  if (k == rows.size()) return a;
  double hi = rows[k].value;
  PlanSweepRow best = rows[k];
  if (k > 0) {
    double lo = rows[k - 1].value;
    for (int it = 0; it < 40 && hi / lo > 1.0 + 1e-4; ++it) {
      const double mid = std::sqrt(lo * hi);
      const PlanPoint p = evaluate(r, model, s.quantity == PlanSweep::Quantity::kRate ? std::optional<double>(mid) : r.rate_hz,
                                   s.quantity == PlanSweep::Quantity::kRate ? r.t_end_ms : std::optional<double>(mid), {});
      if (p.mallaunch_sigma_mrad_s <= target) {
        hi = mid;
        best = {s.quantity, mid, p.pitch_samples + p.yaw_samples, p.mallaunch_sigma_mrad_s, 0.0};
      } else {
        lo = mid;
      }
    }
  }
  a.value = hi;
  a.samples = best.samples;
  a.mallaunch_sigma_mrad_s = best.mallaunch_sigma_mrad_s;
  return a;
}

}  // namespace

PlanResult make_plan(const PlanRequest& given) {
  PlanRequest request = given;
  if (request.criterion.candidates == 0) request.criterion.candidates = selection_candidates();
  if (!(std::isfinite(request.noise_mrad) && request.noise_mrad > 0.0))
    throw ModelError(fmt::format("plan: the noise must be a positive number of mrad (got {})", request.noise_mrad));
  if (!request.pitch && !request.yaw) throw ModelError("plan: no channel is recorded (neither pitch nor yaw)");
  for (const PlanSweep& s : request.sweeps) {
    if (!(std::isfinite(s.lo) && std::isfinite(s.hi) && s.lo > 0.0 && s.lo < s.hi))
      throw ModelError(fmt::format("plan: a {} sweep needs 0 < lo < hi (got {}:{})",
                                   s.quantity == PlanSweep::Quantity::kRate ? "rate" : "t_end", s.lo, s.hi));
    if (s.points < 2 || s.points > 200) throw ModelError(fmt::format("plan: a sweep has 2 to 200 points (got {})", s.points));
    if (s.quantity == PlanSweep::Quantity::kRate && request.pitch_times_ms)
      throw ModelError("plan: a frame-rate sweep needs a uniform sampling, not given instants");
  }
  if (request.target_sigma_mrad_s && !(*request.target_sigma_mrad_s > 0.0))
    throw ModelError(fmt::format("plan: the target sigma must be positive (got {} mrad/s)", *request.target_sigma_mrad_s));

  PlanResult out;
  out.request = request;
  const TwoBodyModel model(request.rocket);
  std::vector<Effect> all;
  for (const EffectInfo& e : effect_catalog()) all.push_back(e.effect);
  out.point = evaluate(request, model, request.rate_hz, request.t_end_ms, all);
  {
    PlanPoint& p = out.point;
    p.goal = goal_spec(request.goal, request.rocket);
    if (const std::string_view problem = goal_spec_problem(p.goal); !problem.empty())
      throw ModelError(fmt::format("plan: {}", problem));
    const Mallaunch m = mallaunch(model, request.eog_display, p.covariance);
    p.rate_component_sigma_mrad_s = std::sqrt(std::max(0.0, 0.5 * m.total.total.covariance.trace()));
    p.goal_decision_probability = decision_probability(p.mallaunch_mrad_s, p.rate_component_sigma_mrad_s, p.goal);
    p.goal_sigma_needed_mrad_s = sigma_to_decide(p.mallaunch_mrad_s, p.goal, kGoalPlanPower);
  }
  if (has_tolerances(request.rocket)) {
    try {
      out.point.rocket_uncertainty = plan_rocket_uncertainty(request, model, out.point);
    } catch (const FitError& e) {
      throw ModelError(fmt::format("plan: {}", e.what()));
    }
  }
  for (const PlanSweep& s : request.sweeps) {
    std::vector<PlanSweepRow> rows;
    for (double v : log_points(s)) rows.push_back(sweep_row(request, model, s.quantity, v));
    if (request.target_sigma_mrad_s) out.target.push_back(cheapest(request, model, s, rows, *request.target_sigma_mrad_s));
    out.sweep.insert(out.sweep.end(), rows.begin(), rows.end());
  }
  return out;
}

void plan_instants(const LeverRecord& rec, std::vector<double>& pitch_ms, std::vector<double>& yaw_ms) {
  pitch_ms.clear();
  yaw_ms.clear();
  for (double t : rec.pitch.time_ms) pitch_ms.push_back(t - rec.t_eog_ms);
  for (double t : rec.yaw.time_ms) yaw_ms.push_back(t - rec.t_eog_ms);
}

Params plan_default_eog() {
  Params p;
  p << 0.8722, 0.1947, -387.0, 128.5, 0.685, 3.214;  // seed paper, GEM 8 least squares
  return p;
}

}  // namespace lever
