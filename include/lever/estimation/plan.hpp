#pragma once
// The plan of an optical-lever setup before the flight (method in docs/plan.md): the
// Cramer-Rao sigmas of the six parameters and of |omega'|, their correlations, the detection
// limit of every catalog effect, sweeps and the cheapest setting reaching a target sigma. One
// typed value (PlanResult); its text and JSON views are report/plan_report, its figure
// report's plan plot, the command app/cli_plan.

#include <optional>
#include <string>
#include <vector>

#include "lever/estimation/detection.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/estimation/goal.hpp"
#include "lever/estimation/tolerance.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

/// A swept quantity of --sweep NAME=LO:HI[:POINTS] (log-spaced).
struct PlanSweep {
  enum class Quantity { kRate, kTEnd };
  Quantity quantity = Quantity::kRate;
  double lo = 0.0, hi = 0.0;
  int points = 12;
};

/// What is planned. Either a uniform sampling (rate_hz over 0..t_end_ms, both instants
/// included) or given instants (per channel, ms after EOG, optionally cut at t_end_ms).
struct PlanRequest {
  Rocket rocket;
  std::string rocket_name;
  std::optional<double> rate_hz;
  std::optional<double> t_end_ms;
  std::optional<std::vector<double>> pitch_times_ms, yaw_times_ms;  ///< set together (plan_instants)
  std::string times_source;                                         ///< the file they came from
  bool pitch = true, yaw = true;
  double noise_mrad = 0.1;
  Params eog_display;  ///< assumed EOG state and misalignment, display units (mrad, mrad/s)
  DetectionCriterion criterion;
  Effect sweep_effect = Effect::kJointStiffness;  ///< the detection limit tabulated in sweeps
  std::vector<PlanSweep> sweeps;
  std::optional<double> target_sigma_mrad_s;
  GoalRequest goal;  ///< --goal-mrad-s, --confidence (else the rocket file's goal, else 10 mrad/s)
};

/// The probability of the right goal decision a plan asks of a flight (docs/goal.md).
inline constexpr double kGoalPlanPower = 0.9;

/// The default sampling when neither a rate nor instants are given.
inline constexpr double kPlanDefaultRate_hz = 1000.0;
inline constexpr double kPlanDefaultTEnd_ms = 250.0;

/// The prediction for one sampling.
struct PlanPoint {
  double rate_hz = 0.0;      ///< 0 for given instants
  double t_end_ms = 0.0;     ///< last instant used
  int pitch_samples = 0, yaw_samples = 0;
  Matrix6 covariance = Matrix6::Zero();  ///< Cramer-Rao, display units
  Params sigma = Params::Zero();
  Matrix6 correlation = Matrix6::Identity();
  double mallaunch_mrad_s = 0.0;          ///< |omega'| at the assumed state
  double mallaunch_sigma_mrad_s = 0.0;
  double c_factor = 0.0;
  /// The goal decision a flight at the assumed state would get (docs/goal.md; the planned point
  /// only): the spec, the probability that it is decided the right way at the predicted sigma
  /// (sqrt(tr C / 2) per component of the rate vector), and the largest sigma per component at
  /// which that probability is kGoalPlanPower (0 when the assumed rate is the goal itself).
  GoalSpec goal;
  double goal_decision_probability = 0.0;
  double goal_sigma_needed_mrad_s = 0.0;
  double rate_component_sigma_mrad_s = 0.0;
  std::vector<DetectionLimit> limits;     ///< every catalog effect
  /// The rocket file's tolerances propagated at the assumed state (the planned point only, not
  /// the sweep rows; empty when the rocket has none). sigma(data) is the Cramer-Rao one.
  std::optional<RocketUncertainty> rocket_uncertainty;
};

struct PlanSweepRow {
  PlanSweep::Quantity quantity{};
  double value = 0.0;  ///< Hz or ms
  int samples = 0;
  double mallaunch_sigma_mrad_s = 0.0;
  double detection_limit = 0.0;  ///< of request.sweep_effect (inf: not detectable)
};

/// The cheapest value of a swept quantity (the others as planned) whose sigma(|omega'|)
/// reaches the target; unset `value` when the range does not reach it.
struct PlanTargetAnswer {
  PlanSweep::Quantity quantity{};
  std::optional<double> value;
  int samples = 0;
  double mallaunch_sigma_mrad_s = 0.0;
};

struct PlanResult {
  PlanRequest request;
  PlanPoint point;
  std::vector<PlanSweepRow> sweep;
  std::vector<PlanTargetAnswer> target;
};

/// The samples (values zero) of a planned sampling; throws ModelError naming the problem of a
/// plan that makes no sense (t_end <= 0, a non-positive rate, too few samples).
FitSamples plan_samples(const PlanRequest& request, std::optional<double> rate_hz, std::optional<double> t_end_ms);

/// Evaluate the plan. Throws ModelError for a plan that cannot be evaluated (fewer samples than
/// parameters, unidentifiable parameters, bad sweep ranges, a rocket without a two-body model).
PlanResult make_plan(const PlanRequest& request);

/// The instants of a record, per channel, in ms after its EOG (a plan "as that flight was sampled").
void plan_instants(const LeverRecord& record, std::vector<double>& pitch_ms, std::vector<double>& yaw_ms);

/// The seed paper's GEM 8 least-squares estimates (display units): a plan's default EOG state.
Params plan_default_eog();

}  // namespace lever
