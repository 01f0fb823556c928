#pragma once
// The closed form's own error at large motion, and the fit corrected for it (docs/diagnose.md
// §M, "Large motion"). The closed-form two-body model is linear in the nose angles and rates;
// on long high-rate records and under a large imbalance the rocket's motion reaches tens of
// mrad and the neglected products of small quantities exceed the lever's noise. The nonlinear
// two-body simulation (model/nonlinear_sim.hpp) has them; the defect is its departure from the
// closed form at an estimate, and a refit of the data less the defect is a defect correction:
// the closed form's Jacobian, the nonlinear model's residual.

#include <vector>

#include <Eigen/Core>

#include "lever/estimation/extended_fit.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/model/effects.hpp"

namespace lever {

/// The nonlinear simulation minus the extended model, nose angles in mrad at the samples'
/// times, both at theta's physical part: the rocket's effects (joint factors, spin drift,
/// launcher rate, imbalance, aero moment) go into the simulation, the instrument's (sensor
/// bias, EOG offset, clock, gains, skew) are left neutral in both, as they act on both alike.
struct LinearisationDefect {
  std::vector<double> pitch_mrad, yaw_mrad;

  /// Sum of squares over both channels in units of noise_mrad^2: how far the defect could move
  /// a chi-square (0 when noise_mrad is not positive).
  double chi2(double noise_mrad) const;
};

/// Throws ModelError when the simulation refuses the samples (times before EOG). `rel_tol`: the
/// simulation's relative tolerance (its absolute one a hundredth of it): 1e-8 holds the defect
/// to ~1e-4 of the lever's noise on any record diagnose sees; the pool, which needs a defect per
/// flight of an archive, may trade digits for time (docs/pool.md §5).
LinearisationDefect linearisation_defect(const ExtendedModel& model, const Eigen::VectorXd& theta,
                                         const FitSamples& samples, double rel_tol = 1e-8);

/// `samples` with the defect taken off their angles: what the closed form should fit.
FitSamples without_defect(const FitSamples& samples, const LinearisationDefect& defect);

/// The fit of `samples` less the defect at the estimate, `rounds` times from `start`: the
/// parameters that minimise the misfit to the nonlinear simulation (to the linearisation's
/// own order). Throws FitError as fit_extended does.
ExtendedFit defect_corrected_fit(const ExtendedModel& model, const ExtendedFit& start, const FitSamples& samples,
                                 int rounds = 2);

}  // namespace lever
