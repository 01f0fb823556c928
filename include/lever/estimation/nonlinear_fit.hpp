#pragma once
// Large motion beyond the defect correction: the extended model's parameters fitted by output
// error on the nonlinear two-body simulation itself (docs/diagnose.md §M, "Large motion"). The
// prediction at theta is the simulation with the rocket's effects of theta (joint factors, spin
// drift, launcher rate, imbalance, aero moment, as lever-sim puts them) read at the instrument's
// times (clock scale, EOG offset) and through the instrument's channels (axis skew, channel
// gains, sensor bias): the same instrument effects the closed form applies to its columns.

#include <vector>

#include <Eigen/Core>

#include "lever/estimation/extended_fit.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/model/effects.hpp"

namespace lever {

/// Ceres iterations of the output-error fit. It starts at the defect-corrected (or closed-form)
/// estimate, within the linearisation's error of the minimum, where Levenberg-Marquardt
/// converges in a few steps (measured: 3-8); each step costs 2 p + 1 simulations, so the limit
/// bounds the stage's time (docs/performance.md); a fit that needs more stops at the last
/// iterate, scored by its own residual.
inline constexpr int kNonlinearFitIterations = 10;
/// The chord's sensitivities are taken again at the last iterate while a solve of
/// kNonlinearFitIterations steps stops short of convergence, at most this many times in all.
inline constexpr int kNonlinearFitRounds = 3;

/// The record as the nonlinear simulation predicts it at theta (fit units), nose angles in mrad
/// at the samples' times. Throws ModelError when the simulation refuses the times (an EOG offset
/// moving a sample before the true EOG) or fails.
void nonlinear_predict(const ExtendedModel& model, const Eigen::VectorXd& theta, const FitSamples& samples,
                       Eigen::VectorXd& pitch_mrad, Eigen::VectorXd& yaw_mrad, double rel_tol = 1e-8);

/// The transverse angular momentum over I_T right after EOG, (pitch, yaw) mrad/s, of the
/// nonlinear simulation at theta (fit units), read as true_transverse_rate_mrad_s reads the
/// truth: the momentum of a large motion that the closed form's linear map only approximates
/// (docs/diagnose.md §M, "Large motion"). Throws ModelError when the simulation fails.
Eigen::Vector2d nonlinear_transverse_rate_mrad_s(const ExtendedModel& model, const Eigen::VectorXd& theta);

/// The output-error fit of `samples` on the nonlinear simulation, from `start` (fit units):
/// unweighted least squares in Ceres, every parameter's sensitivity by central differences of
/// the simulation; the statistics (noise, covariance sigma^2 (J'J)^-1, BIC, residuals) as
/// fit_extended fills them. After kNonlinearFitIterations the last iterate is returned, scored by
/// its own residual (an upper bound of the minimum's RSS). Throws FitError when the simulation
/// cannot be evaluated at the start or the solution.
ExtendedFit fit_nonlinear(const ExtendedModel& model, const FitSamples& samples, const Eigen::VectorXd& start);

/// The chi-square, in the fit's noise, of the defect's change over the last round of the defect
/// correction above which the correction is said not to carry the closed form's error: it
/// could then still move the fit's BIC by more than 1, a sixth of the credible window.
inline constexpr double kDefectSettledChi2 = 1.0;

/// The defect correction of linearisation.hpp with its own check: `carried` is false when the
/// defect at the corrected estimate differs from the one the last refit subtracted by more than
/// chi-square kDefectSettledChi2 in the fit's noise (the fixed-point iteration has not settled
/// within the noise: the closed form's Jacobian no longer carries the nonlinear model's error),
/// or when a refit or the simulation failed.
struct DefectCorrection {
  ExtendedFit fit;           ///< the last successful refit (the start when none succeeded)
  bool carried = false;
  double step_chi2 = 0.0;    ///< chi-square of the defect's last change (infinite on a failure)
};
DefectCorrection correct_for_large_motion(const ExtendedModel& model, const ExtendedFit& start,
                                          const FitSamples& samples, int rounds = 2);

}  // namespace lever
