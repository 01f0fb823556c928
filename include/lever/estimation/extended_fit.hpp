#pragma once
// The extended fit: the two-body model with catalog effects added (model/effects.hpp), fitted by
// least squares in Ceres (linear parameters with their exact columns, nonlinear ones located on
// a grid and then refined jointly), its statistics, the carry-over of an estimate between
// nested models, and the extended Jacobian. Every stage of a diagnosis (selection, outliers,
// alternatives, headline, detection limits, the large-motion fit) fits through here and none of
// them is needed to do so. docs/diagnose.md §F and §G.

#include <string>
#include <vector>

#include <Eigen/Core>

#include "lever/estimation/fit.hpp"
#include "lever/estimation/residual_tests.hpp"
#include "lever/model/effects.hpp"

namespace lever {

/// A located parameter's runner-up basin (the grid's second-lowest local minimum) is refined as
/// well where its profile RSS is within this many noise variances of the best grid point's: a
/// grid point is off the basin's floor by up to half a step, so two basins 25 variances (5 sigma
/// on one parameter) apart on the grid may still swap order at their floors (docs/diagnose.md §G).
inline constexpr double kRunnerUpChi2 = 25.0;

/// A least-squares fit of an extended model (unweighted, in mrad).
struct ExtendedFit {
  std::vector<Effect> effects;
  std::vector<ExtendedParamInfo> params;
  Eigen::VectorXd theta;       ///< estimates, fit units (effects.hpp)
  Eigen::VectorXd sigma;       ///< 1-sigma from the Jacobian, scaled by the residual variance
  Eigen::MatrixXd covariance;
  int n = 0;                   ///< samples
  int p = 0;                   ///< parameters
  double rss = 0.0;            ///< sum of squared residuals, mrad^2
  double noise_mrad = 0.0;     ///< sqrt(rss / (n - p))
  double pitch_rms_mrad = 0.0, yaw_rms_mrad = 0.0, max_abs_residual_mrad = 0.0;
  double bic = 0.0;
  double whiteness_p = 1.0;    ///< Ljung-Box over both channels
  std::vector<double> pitch_residual_mrad, yaw_residual_mrad;  ///< data - model
  std::vector<double> pitch_model_mrad, yaw_model_mrad;

  /// Value and sigma of a named parameter (NaN when absent).
  double value(const std::string& name) const;
  double sigma_of(const std::string& name) const;
};

/// theta of `from` carried over by parameter name into `to`'s layout, new parameters neutral:
/// how every nested model of the selection, the headline and the detection limits starts.
Eigen::VectorXd carry_over(const ExtendedFit& from, const ExtendedModel& to);
/// The same for an estimate `theta` laid out as `from`'s parameters.
Eigen::VectorXd carry_over(const ExtendedModel& from, const Eigen::VectorXd& theta, const ExtendedModel& to);

/// Fit the extended model, starting from `start` (fit units). Nonlinear parameters whose
/// effect is new (value still neutral in start) are first located on a grid (docs §G).
ExtendedFit fit_extended(const ExtendedModel& model, const FitSamples& samples, const Eigen::VectorXd& start);

/// Where and how the residuals of a fit disagree with white noise.

/// Sensitivity of the stacked samples (pitch rows, then yaw rows; mrad per fit unit) to every
/// parameter of the extended model at theta: exact columns for the linear parameters, central
/// differences with each parameter's fd_step for the nonlinear ones.
Eigen::MatrixXd extended_jacobian(const ExtendedModel& model, const FitSamples& samples, const Eigen::VectorXd& theta);

/// sigma^2 (J'J)^-1 through the SVD of J, directions of J below 1e-12 of its largest singular
/// value left out: the covariance of every extended fit, closed form or nonlinear.
Eigen::MatrixXd least_squares_covariance(const Eigen::MatrixXd& J, double noise_mrad);

/// The Ljung-Box test of the two channels' residuals together (statistics and degrees of
/// freedom added); `out` receives the combined test when given. Returns its p-value.
double ljung_box_both(const std::vector<double>& pitch_residual, const std::vector<double>& yaw_residual,
                      residual_tests::TestResult* out = nullptr);

}  // namespace lever
