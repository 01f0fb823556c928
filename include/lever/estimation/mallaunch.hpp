#pragma once
// The vibration-induced mallaunch rate and the misalignment's mean-rate map: physics of an
// estimate, computed once per fit (fit_flight, make_report) and stored in the Report, so
// that every view (table, JSON, plot, batch row) prints the same numbers.
// Derivation: docs/two-body-model.md section 7 (C factor), docs/fitting.md section 6.

#include <string>
#include <vector>

#include <Eigen/Core>

#include "lever/estimation/goal.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

/// A transverse rate at EOG, (pitch, yaw) = rates about the ground's Y and Z axes, with its
/// covariance and the magnitude's first-order sigma.
struct RateVector {
  Eigen::Vector2d rate_mrad_s = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();  ///< (mrad/s)^2
  double magnitude_mrad_s = 0.0;
  double sigma_mrad_s = 0.0;  ///< of the magnitude, propagated through the covariance
};

/// The rate and covariance as a RateVector (magnitude and its propagated sigma).
RateVector rate_vector(const Eigen::Vector2d& rate_mrad_s, const Eigen::Matrix2d& covariance);

/// One source of the transverse angular momentum at EOG (docs/diagnose.md §M).
struct RateSource {
  std::string name;  ///< "vibration", "launcher_rate", "dynamic_imbalance"
  RateVector rate;
};

/// The total transverse rate at EOG, H_perp / I_T of the whole rocket right after EOG, and its
/// split by source (the sources add as vectors; their covariances do not, as they share
/// estimated parameters: the total's covariance is propagated whole).
struct TransverseRate {
  RateVector total;
  std::vector<RateSource> sources;  ///< vibration first, then the catalog's order
};

/// The total transverse rate of a fit: `map` is the 2 x n momentum map of the linear
/// parameters (ExtendedModel::transverse_rate_map, or eog_transverse_rate_map for the six base
/// parameters), `value` and `covariance` their estimates (fit units), and `source_of` names the
/// source of each column ("" for a column that carries no momentum, e.g. a sensor bias).
TransverseRate transverse_rate(const Eigen::MatrixXd& map, const Eigen::VectorXd& value,
                               const Eigen::MatrixXd& covariance, const std::vector<std::string>& source_of);

/// Vibration-induced mallaunch rate and the misalignment's contribution to the mean rate.
struct Mallaunch {
  /// The factor applied: C from the angular momentum at EOG (TwoBodyModel::momentum_c_factor).
  double c_factor = 0.0;
  double precession_share = 0.0;      ///< the precession mode's share (TwoBodyModel::precession_share)
  double c_factor_paper = 0.0;        ///< the paper's printed formula, for comparison
  /// The vibration-induced rate: H_perp / I_T of the Eq. (6) state, C (dTheta_n0, dPsi_n0) plus
  /// the small spin-coupled share of the nose angles (docs/two-body-model.md §7).
  double rate_pitch_mrad_s = 0.0;
  double rate_yaw_mrad_s = 0.0;
  double sigma_pitch_mrad_s = 0.0;
  double sigma_yaw_mrad_s = 0.0;
  double magnitude_mrad_s = 0.0;      ///< |omega'|
  double sigma_mrad_s = 0.0;          ///< propagated through the covariance (first order)
  /// Every source of transverse angular momentum at EOG; for the base model the vibration alone.
  TransverseRate total;
  /// The goal decision on the total rate: filled by make_report with the report's GoalSpec
  /// (assess_goal below); mallaunch() leaves it unassessed, as the tolerance and plan loops that
  /// call it many times never print it.
  GoalAssessment goal;
  /// Mean transverse rate of the nose caused by the misalignment alone (drift of the mean
  /// axis per the closed-form model), components and magnitude with its sigma.
  double misalignment_pitch_mrad_s = 0.0;
  double misalignment_yaw_mrad_s = 0.0;
  double misalignment_mrad_s = 0.0;
  double misalignment_sigma_mrad_s = 0.0;
};

/// The vibration-induced rate (H_perp / I_T of the Eq. (6) state) with uncertainty from `covariance` (display units);
/// `rate_map` is misalignment_rate_map(model).
Mallaunch mallaunch(const TwoBodyModel& model, const Params& value, const Matrix6& covariance,
                    const Eigen::Matrix2d& rate_map);

/// The goal assessment of a total rate (one estimate, weight 1).
GoalAssessment assess_goal(const RateVector& total, const GoalSpec& spec);

/// Same, looking the rate map up (misalignment_rate_map).
Mallaunch mallaunch(const TwoBodyModel& model, const Params& value, const Matrix6& covariance);

/// The misalignment's mean-rate map: d(mean nose rate)/d(alpha) as a 2x2 matrix
/// [pitch; yaw] x [alpha_y, alpha_z] (mrad/s per mrad), from the slope of the influence
/// functions' mean line over 0..span_s (at least 0.05 s).
///
/// A pure function of the model costing four 50-sample fits; a batch refits thousands of
/// flights of one rocket, so the last few maps are remembered process-wide, keyed by
/// rocket_fingerprint (model/rocket_fingerprint.hpp), the thrust model and the span: a
/// changed rocket field is never served a stale map.
Eigen::Matrix2d misalignment_rate_map(const TwoBodyModel& model, double span_s = 0.2);

}  // namespace lever
