#pragma once
// The rocket's own uncertainty in the estimates: the rocket file's optional tolerances
// (relative 1-sigma per rocket factor, model/rocket_factors.hpp) propagated, linearised, into
// the six estimates and the mallaunch rate. docs/tolerances.md.
//
// d(estimate)/d(factor) is taken by refitting the same samples (fixed data, fixed weights) with
// the factor at 1 +- 1e-4 (central differences), so that it goes through everything the rocket
// changes: the influence functions, the Eq. (6) state, C and I_T. The factors are independent,
// so their variances add. Linearised: the fit's response to the stiffness and the transverse
// inertias (the bending frequency) is curved on the scale of a 1% tolerance for records of
// many bending cycles, where a Monte Carlo over the rocket gives more (docs/tolerances.md).

#include <string>
#include <vector>

#include "lever/estimation/fit.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

/// One rocket factor's share of the uncertainty.
struct FactorEffect {
  int factor = -1;                   ///< index in rocket_factor_names()
  std::string name;                  ///< its name, e.g. "joint_stiffness"
  double tolerance = 0.0;            ///< relative 1-sigma from the rocket file
  /// The slopes at the file's value: d(estimate)/d(factor) in display units per unit factor,
  /// d(pitch, yaw rate)/d(factor) and d|omega'|/d(factor).
  Params d_value = Params::Zero();
  Eigen::Vector2d d_rate_mrad_s = Eigen::Vector2d::Zero();
  double d_magnitude_mrad_s = 0.0;
  double rate_sigma_mrad_s = 0.0;    ///< |d_magnitude| * tolerance: its share of sigma_rocket
};

/// The three sigmas of every estimate and of the mallaunch rate: sigma(data) (the fit's
/// headline sigma), sigma(rocket) (the tolerances), and the combined sqrt of the sum of
/// squares (the two are independent: the data's noise does not know the rocket's drawing).
struct RocketUncertainty {
  std::vector<FactorEffect> factors;  ///< the factors with a tolerance, in factor order
  Matrix6 covariance = Matrix6::Zero();  ///< of the estimates from the rocket, display units
  Params sigma_data = Params::Zero();
  Params sigma_rocket = Params::Zero();
  Params sigma_combined = Params::Zero();
  double rate_sigma_data_mrad_s = 0.0;      ///< of |omega'|
  double rate_sigma_rocket_mrad_s = 0.0;
  double rate_sigma_combined_mrad_s = 0.0;
  /// The factor with the largest share of sigma_rocket(|omega'|), "" when none has a tolerance.
  std::string dominant;
  std::vector<std::string> warnings;
};

/// Propagate the tolerances of model.rocket() into the fit `base` of `samples` (made with
/// `options`) and its mallaunch rate `base_rate`. A factor whose refit fails is left out with a
/// warning. With no tolerance the result has sigma_rocket = 0 and sigma_combined = sigma_data.
RocketUncertainty propagate_tolerances(const TwoBodyModel& model, const FitSamples& samples,
                                       const FitOptions& options, const FitResult& base,
                                       const Mallaunch& base_rate);

}  // namespace lever
