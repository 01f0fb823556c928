#pragma once
// The rocket's own uncertainty in the estimates: the rocket file's optional tolerances
// (relative 1-sigma per rocket factor, model/rocket_factors.hpp) propagated into the six
// estimates and the mallaunch rate, linearised where that holds and by a Monte Carlo over the
// rocket where it does not. docs/tolerances.md.
//
// d(estimate)/d(factor) is taken by refitting the same samples (fixed data, fixed weights) with
// the factor at 1 +- 1e-4 (central differences), so that it goes through everything the rocket
// changes: the influence functions, the Eq. (6) state, C and I_T. The factors are independent,
// so their variances add. The fit's response to the stiffness and the transverse inertias (the
// bending frequency) is curved on the scale of a 1% tolerance for records of many bending
// cycles: each factor is refitted at 1 +- its tolerance too, and where the tangent misses those
// refits the sigmas come from kRocketDraws drawn rockets instead (docs/tolerances.md).

#include <cstdint>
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

/// How sigma(rocket) was found: the tangent (first order, with each factor's share), or the
/// spread over rockets drawn from the tolerances (the shares stay the first-order ones).
enum class RocketSigmaMethod { kLinearised, kMonteCarlo };

/// The Monte Carlo over the rocket: 2,000 draws (the sigma to ~1.6%, 1/sqrt(2 N)), about 50 ms
/// for a GEM 8 record; a fixed seed, so the same record gives the same bytes every run.
inline constexpr int kRocketDraws = 2000;
inline constexpr std::uint64_t kRocketDrawSeed = 0x6c65766572666974;  // "leverfit"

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
  RocketSigmaMethod method = RocketSigmaMethod::kLinearised;
  int draws = 0;                                  ///< Monte Carlo draws used (0: linearised)
  double rate_sigma_rocket_linearised_mrad_s = 0.0;  ///< the first-order sigma, kept for comparison
  double tangent_miss_mrad_s = 0.0;  ///< |omega'| at 1 +- s against the tangent, summed over factors
  std::vector<std::string> warnings;
};

/// "linearised" or "monte_carlo": the JSON views' name of the method.
const char* rocket_sigma_method_name(RocketSigmaMethod method);

/// One line for the text views: how sigma(rocket) was found, and the first-order figure when
/// the Monte Carlo replaced it.
std::string rocket_sigma_method_text(const RocketUncertainty& u);

/// Propagate the tolerances of model.rocket() into the fit `base` of `samples` (made with
/// `options`) and its mallaunch rate `base_rate`. A factor whose refit fails is left out with a
/// warning. With no tolerance the result has sigma_rocket = 0 and sigma_combined = sigma_data.
RocketUncertainty propagate_tolerances(const TwoBodyModel& model, const FitSamples& samples,
                                       const FitOptions& options, const FitResult& base,
                                       const Mallaunch& base_rate);

}  // namespace lever
