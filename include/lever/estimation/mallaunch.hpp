#pragma once
// The vibration-induced mallaunch rate and the misalignment's mean-rate map: physics of an
// estimate, computed once per fit (fit_flight, make_report) and stored in the Report, so
// that every view (table, JSON, plot, batch row) prints the same numbers.
// Derivation: docs/two-body-model.md section 7 (C factor), docs/fitting.md section 6.

#include <Eigen/Core>

#include "lever/model/two_body.hpp"

namespace lever {

/// The paper's stated goal for the mallaunch rate of free-flight rockets (mrad/s).
inline constexpr double kMallaunchGoal_mrad_s = 10.0;

/// Vibration-induced mallaunch rate and the misalignment's contribution to the mean rate.
struct Mallaunch {
  double c_factor = 0.0;              ///< exact C of the model (TwoBodyModel::c_factor)
  double c_factor_paper = 0.0;        ///< the paper's printed formula, for comparison
  double rate_pitch_mrad_s = 0.0;     ///< omega'_20 = C dTheta_n0
  double rate_yaw_mrad_s = 0.0;       ///< omega'_30 = C dPsi_n0
  double sigma_pitch_mrad_s = 0.0;
  double sigma_yaw_mrad_s = 0.0;
  double magnitude_mrad_s = 0.0;      ///< |omega'|
  double sigma_mrad_s = 0.0;          ///< propagated through the covariance (first order)
  double goal_mrad_s = kMallaunchGoal_mrad_s;
  /// Mean transverse rate of the nose caused by the misalignment alone (drift of the mean
  /// axis per the closed-form model), components and magnitude with its sigma.
  double misalignment_pitch_mrad_s = 0.0;
  double misalignment_yaw_mrad_s = 0.0;
  double misalignment_mrad_s = 0.0;
  double misalignment_sigma_mrad_s = 0.0;

  bool exceeds_goal() const { return magnitude_mrad_s > goal_mrad_s; }
};

/// omega' = C (dTheta_n0, dPsi_n0) with uncertainty from `covariance` (display units);
/// `rate_map` is misalignment_rate_map(model).
Mallaunch mallaunch(const TwoBodyModel& model, const Params& value, const Matrix6& covariance,
                    const Eigen::Matrix2d& rate_map);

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
