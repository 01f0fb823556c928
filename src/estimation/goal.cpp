// The goal decision (goal.hpp; docs/goal.md).
#include "lever/estimation/goal.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include <boost/math/tools/roots.hpp>

namespace lever {

std::string_view to_string(GoalDecision d) {
  switch (d) {
    case GoalDecision::kMeets: return "meets";
    case GoalDecision::kExceeds: return "exceeds";
    case GoalDecision::kUndecided: break;
  }
  return "undecided";
}

GoalDecision decide_goal(double p_exceeds, double confidence) {
  if (p_exceeds < 1.0 - confidence) return GoalDecision::kMeets;
  if (p_exceeds > confidence) return GoalDecision::kExceeds;
  return GoalDecision::kUndecided;
}

GoalAssessment assess_goal(std::span<const stats::PlanarEstimate> total, const GoalSpec& spec) {
  GoalAssessment g;
  g.goal_mrad_s = spec.goal_mrad_s;
  g.confidence = spec.confidence;
  g.p_exceeds = stats::exceedance_probability(total, spec.goal_mrad_s);
  g.decision = decide_goal(g.p_exceeds, spec.confidence);
  const stats::MagnitudeInterval i = stats::magnitude_interval(total, spec.confidence);
  g.rate_low_mrad_s = i.low;
  g.rate_high_mrad_s = i.high;
  return g;
}

GoalSpec goal_spec(const GoalRequest& request, const Rocket& rocket) {
  return {request.goal_mrad_s ? *request.goal_mrad_s : rocket.goal_mrad_s.value_or(kMallaunchGoal_mrad_s),
          request.confidence};
}

std::string_view goal_spec_problem(const GoalSpec& spec) {
  if (!(spec.goal_mrad_s > 0.0) || !std::isfinite(spec.goal_mrad_s)) return "the goal must be a rate above 0 mrad/s";
  if (!(spec.confidence > 0.5 && spec.confidence < 1.0)) return "the confidence must lie between 0.5 and 1 (exclusive)";
  return "";
}

namespace {

// The t at which the isotropic magnitude CDF at rho = goal reaches `prob`.
double boundary_quantile(double prob, double goal, double sigma) {
  const Eigen::Matrix2d cov = sigma * sigma * Eigen::Matrix2d::Identity();
  const auto f = [&](double t) { return stats::magnitude_cdf(t, goal, cov).low - prob; };
  double hi = goal + 12.0 * sigma;
  std::uintmax_t it = 200;
  const auto r = boost::math::tools::toms748_solve(f, 0.0, hi, boost::math::tools::eps_tolerance<double>(40), it);
  return 0.5 * (r.first + r.second);
}

}  // namespace

double decision_probability(double rate, double sigma, const GoalSpec& spec) {
  if (!(sigma > 0.0)) return 1.0;
  const Eigen::Matrix2d cov = sigma * sigma * Eigen::Matrix2d::Identity();
  if (rate <= spec.goal_mrad_s) {
    const double q = boundary_quantile(1.0 - spec.confidence, spec.goal_mrad_s, sigma);
    return stats::magnitude_cdf(q, rate, cov).low;
  }
  const double q = boundary_quantile(spec.confidence, spec.goal_mrad_s, sigma);
  return 1.0 - stats::magnitude_cdf(q, rate, cov).low;
}

double sigma_to_decide(double rate_mrad_s, const GoalSpec& spec, double power) {
  const double gap = std::abs(rate_mrad_s - spec.goal_mrad_s);
  if (!(gap > 0.0)) return 0.0;
  // Falls with sigma: from 1 at sigma -> 0 to below `power` once sigma is a few gaps.
  const auto f = [&](double sigma) { return decision_probability(rate_mrad_s, sigma, spec) - power; };
  double lo = 1e-6 * gap, hi = gap;
  while (f(hi) > 0.0 && hi < 1e3 * gap) hi *= 2.0;
  if (!(f(lo) > 0.0) || f(hi) > 0.0) return 0.0;
  std::uintmax_t it = 200;
  const auto r = boost::math::tools::toms748_solve(f, lo, hi, boost::math::tools::eps_tolerance<double>(30), it);
  return 0.5 * (r.first + r.second);
}

}  // namespace lever
