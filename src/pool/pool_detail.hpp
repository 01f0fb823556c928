#pragma once
// Private to src/pool: the per-flight data of a pool and its linearisation in the shared
// factors, shared by the Ceres problem (pool_problem.cpp) and the statistics (pool.cpp).

#include <array>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "lever/estimation/fit.hpp"
#include "lever/model/effects.hpp"
#include "lever/model/rocket.hpp"

namespace lever::pool_detail {

/// A flight as the pooled problem sees it: stacked samples (pitch rows then yaw rows, as
/// stacked_influence), their weights 1/sigma, and its current parameters: the six EOG ones
/// (display units), then those of the per-flight effects (fit units, effects.hpp).
struct FlightData {
  FitSamples samples;
  Eigen::VectorXd y;  ///< mrad
  Eigen::VectorXd w;  ///< 1/mrad
  Eigen::VectorXd p;
  /// Degrees of freedom of the estimated noise behind w, as the shared factors see it: the
  /// Satterthwaite combination of the channels' (samples less leverage), weighted by their share
  /// of the factors' information; infinite when w is given, not estimated.
  double noise_dof = std::numeric_limits<double>::infinity();
};

/// The influence functions of one flight at the reference factors f_ref, A0, and their
/// derivatives B_k = dA/dF_k (central differences of the closed form, docs/pool.md §2):
/// the model of the flight is (A0 + sum_k (F_k - f_ref_k) B_k) p to first order in F. The
/// columns are the six EOG parameters' then the per-flight effects' (ExtendedModel::design).
struct Linearisation {
  Eigen::MatrixXd A0;
  std::vector<Eigen::MatrixXd> B;
};

/// The relative step of the central differences in the factors.
inline constexpr double kFactorStep = 1e-5;

/// The rocket file's rocket with the shared factors `share` set to `factors`.
Rocket rocket_at(const Rocket& rocket, const std::vector<int>& share, const Eigen::VectorXd& factors);

/// The linearisation of every flight at `factors` (1 + 2K models, each shared by all flights),
/// with the influence columns of the per-flight effects after the six (none: the base model's).
std::vector<Linearisation> linearise(const Rocket& rocket, const std::vector<int>& share, const Eigen::VectorXd& factors,
                                     const std::vector<FlightData>& flights, const std::vector<Effect>& per_flight);

/// The free columns of a flight's parameter vector of `size`: the six less the held ones, then
/// every per-flight effect's (never held).
std::vector<int> free_columns(const std::array<bool, kNumParams>& fixed, Eigen::Index size);

/// One Ceres solve of the linearised pooled problem (DENSE_SCHUR, flights eliminated first;
/// a flight's block is its 6 + m parameters, all flights in one buffer in their order): updates
/// every flight's p and returns the new factors; `iterations` gets Ceres' count. With a
/// robust loss each sample is its own residual block (the loss acts per sample, as in a fit);
/// without, each flight is one block.
Eigen::VectorXd solve_linearised(std::vector<FlightData>& flights, const std::vector<Linearisation>& lin,
                                 const Eigen::VectorXd& f_ref, const Eigen::VectorXd& prior_sigma,
                                 const std::array<bool, kNumParams>& fixed, const LossSpec& loss, int threads,
                                 int& iterations);

/// sqrt(rho'(r^2)) of each sample at the flight's current p (1 for the squared loss): the
/// factor Ceres' covariance applies to the Jacobian's rows under a robust loss (the curvature
/// term dropped, as in the single fit, docs/fitting.md §2).
Eigen::VectorXd robust_row_factors(const FlightData& flight, const Linearisation& lin, const LossSpec& loss);

}  // namespace lever::pool_detail
