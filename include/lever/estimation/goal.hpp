#pragma once
// The goal decision: does a flight's total mallaunch rate meet the goal (docs/goal.md)? The one
// place that decides it; every view (table, JSON, HTML, Python, batch row, archive page) prints
// the GoalAssessment it is given.

#include <optional>
#include <span>
#include <string_view>

#include "lever/estimation/stats.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

/// The paper's stated goal for the mallaunch rate of free-flight rockets (mrad/s), the default
/// of `--goal-mrad-s` and of the rocket file's `goal_mrad_s`.
inline constexpr double kMallaunchGoal_mrad_s = 10.0;

/// The default confidence of the decision and of the rate's interval (`--confidence`).
inline constexpr double kGoalConfidence = 0.95;

/// What a report decides about: the goal and the confidence a decision needs.
struct GoalSpec {
  double goal_mrad_s = kMallaunchGoal_mrad_s;
  double confidence = kGoalConfidence;  ///< in (0.5, 1)
};

enum class GoalDecision { kMeets, kExceeds, kUndecided };

/// "meets", "exceeds", "undecided" (the JSON's and the batch summary's words).
std::string_view to_string(GoalDecision d);

/// The decision rule (docs/goal.md): meets when p_exceeds < 1 - c, exceeds when p_exceeds > c,
/// undecided otherwise.
GoalDecision decide_goal(double p_exceeds, double confidence);

/// A decision with what it rests on, and the interval of the total rate at the same confidence.
struct GoalAssessment {
  double goal_mrad_s = kMallaunchGoal_mrad_s;
  double confidence = kGoalConfidence;
  double p_exceeds = 0.0;  ///< stats::exceedance_probability of the total rate
  GoalDecision decision = GoalDecision::kUndecided;
  /// The total rate's confidence interval at `confidence` (stats::magnitude_interval), >= 0.
  double rate_low_mrad_s = 0.0;
  double rate_high_mrad_s = 0.0;
};

/// The assessment of a total rate given as one estimate or a mixture of estimates (the credible
/// models under diagnose, with their weights).
GoalAssessment assess_goal(std::span<const stats::PlanarEstimate> total, const GoalSpec& spec);

/// What a front end asks for: the goal when given (--goal-mrad-s), and the confidence.
struct GoalRequest {
  std::optional<double> goal_mrad_s;
  double confidence = kGoalConfidence;
};

/// The spec of a flight: the requested goal when given, else the rocket file's [goal]
/// mallaunch_rate_mrad_s, else kMallaunchGoal_mrad_s; and the confidence.
GoalSpec goal_spec(const GoalRequest& request, const Rocket& rocket);

/// Whether a spec is usable: a goal above 0 and a confidence in (0.5, 1); the message names
/// what is wrong ("" when it is fine).
std::string_view goal_spec_problem(const GoalSpec& spec);

/// The probability that a flight whose true total rate is `rate_mrad_s`, estimated with an
/// isotropic `sigma_mrad_s` per component, is decided the right way: `meets` for a rate at or
/// below the goal, `exceeds` above it.
double decision_probability(double rate_mrad_s, double sigma_mrad_s, const GoalSpec& spec);

/// The standard deviation per component at which a flight whose true rate is `rate_mrad_s`
/// (isotropic noise) is decided with probability `power` (meets below the goal, exceeds above),
/// docs/goal.md; 0 when the rate is at the goal (no sigma decides it). Used by `plan`.
double sigma_to_decide(double rate_mrad_s, const GoalSpec& spec, double power = 0.5);

}  // namespace lever
