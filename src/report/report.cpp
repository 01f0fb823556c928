// The lever-fit report (report.hpp): make_report and the Report's accessors. Its views live
// beside it: the table (report_table.cpp), the JSON (report_json.cpp, the schema written once
// for both writers of json_writer.hpp) and the residual CSV (residuals_csv.cpp).
#include "lever/report/report.hpp"

#include <cmath>
#include <memory>
#include <stdexcept>
#include <vector>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "lever/report/goal_text.hpp"
#include "report_residuals.hpp"

namespace lever {

namespace detail {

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

}  // namespace detail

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
    r.least_squares_mallaunch->goal = assess_goal(r.least_squares_mallaunch->total.total, context.goal);
  }
  if (r.graphical) {
    r.graphical_mallaunch = lever::mallaunch(*r.model, r.graphical->value, r.graphical->covariance, rate_map);
    r.graphical_mallaunch->goal = assess_goal(r.graphical_mallaunch->total.total, context.goal);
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
  if (m.goal.decision == GoalDecision::kExceeds) {
    r.warnings.push_back(fmt::format("the mallaunch rate exceeds the {:g} mrad/s goal (P = {} at {:g}% confidence)",
                                     m.goal.goal_mrad_s, probability_text(m.goal.p_exceeds), 100.0 * m.goal.confidence));
  }
  return r;
}

Report make_report(const ReportContext& context, const TwoBodyModel& model, FitSamples samples,
                   std::optional<FitResult> least_squares, std::optional<GraphicalResult> graphical) {
  return make_report(context, std::make_shared<const TwoBodyModel>(model), std::move(samples),
                     std::move(least_squares), std::move(graphical));
}

}  // namespace lever
