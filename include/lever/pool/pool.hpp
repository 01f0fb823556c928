#pragma once
// `lever-fit pool`: one least-squares problem over the flights of one rocket type, for the
// rocket factors they share (docs/pool.md). Each flight keeps its six EOG parameters; the
// shared factors (model/rocket_factors.hpp, e.g. joint_stiffness) are common to all and are
// eliminated last by Ceres' Schur-complement solver. The rocket file's tolerances enter as
// prior terms. Per-flight own estimates give a homogeneity test that names the odd flights.
// Catalog effects linear in their parameters (sensor_bias, launcher_rate, dynamic_imbalance)
// may be per-flight: each flight then has its own parameters of them besides its six.

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "lever/estimation/fit.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/effects.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

/// One flight of a pool: its path (as given or walked) and record.
struct PoolInput {
  std::string path;
  LeverRecord record;
};

/// The catalog effects that can be per-flight: those whose parameters all enter the model
/// linearly (constant design columns at given factors), in catalog order. The others change
/// the influence functions themselves and are refused (docs/pool.md §1).
std::vector<Effect> per_flight_effects();

/// Catalog names to per-flight effects. Throws std::invalid_argument with a one-line message
/// (an unknown name, an effect nonlinear in its parameters, a name given twice); front ends
/// prefix their flag ("--per-flight: ...").
std::vector<Effect> parse_per_flight(const std::vector<std::string>& names);

/// The closed form's own error at large motion (docs/pool.md §5): off, on (every flight
/// corrected), or auto (estimated on a few flights; every flight corrected when it would move a
/// shared factor by more than kPoolLargeMotionShift of its sigma).
enum class LargeMotionMode { kAuto, kOn, kOff };

/// "auto", "on", "off": the flag's and pool.json's names.
const char* large_motion_mode_name(LargeMotionMode mode);
/// The mode of a name; throws std::invalid_argument naming the three.
LargeMotionMode parse_large_motion_mode(const std::string& name);

/// auto's threshold: the estimated shift of any shared factor, in its sigmas.
inline constexpr double kPoolLargeMotionShift = 0.2;
/// auto's sample: at most this many flights, evenly spread over the archive's order.
inline constexpr int kPoolLargeMotionSample = 32;

struct PoolOptions {
  std::vector<int> share;             ///< rocket factor indices (rocket_factor_index), no repeats
  std::vector<Effect> per_flight;     ///< per-flight catalog effects (per_flight_effects()), no repeats
  FitOptions fit;                     ///< fixed parameters and channel noise of the per-flight fits
  std::optional<double> t_max_ms;     ///< fit window of every flight
  bool priors = true;                 ///< the rocket's tolerances of the shared factors as priors
  double flag_level = 0.01;           ///< family-wise level of naming a flight (Bonferroni over flights)
  int max_outer = 12;                 ///< relinearisations of the influence functions (and reweightings)
  /// Re-estimate each flight's channel noise at the pooled solution from its own best fit
  /// (docs/pool.md §3, "Weights"); off: the first fits' weights, made with the file's rocket.
  bool reestimate_weights = true;
  int threads = 1;                    ///< Ceres threads; 1 (the command) gives the same bytes every run
  LargeMotionMode large_motion = LargeMotionMode::kAuto;
  int defect_jobs = 1;                ///< threads of the large-motion simulations (any: the same bytes)
};

/// What the large-motion check found (docs/pool.md §5).
struct PoolLargeMotion {
  LargeMotionMode mode = LargeMotionMode::kAuto;
  int flights_checked = 0;     ///< flights whose defect was simulated for the estimate
  double defect_chi2 = 0.0;    ///< sum over those flights of the whitened defect, squared
  /// The estimated move of each shared factor, in its sigmas, were every flight corrected (from
  /// the checked flights, scaled to the archive).
  Eigen::VectorXd estimated_shift_sigma;
  /// The move the correction made, in the sigmas (zeros when not applied).
  Eigen::VectorXd shift_sigma;
  bool applied = false;        ///< every flight refitted to its data less its defect
};

/// A flight's part of the pooled result.
struct PoolFlight {
  std::string path;
  int samples = 0;
  double pitch_noise_mrad = 0.0, yaw_noise_mrad = 0.0;  ///< the weights (re-estimated at the pooled solution)
  Params nominal = Params::Zero();      ///< its estimate with the rocket file's values
  Params pooled = Params::Zero();       ///< its estimate in the pooled problem
  Eigen::VectorXd effect;               ///< its per-flight effects' parameters (PoolResult::per_flight_params)
  Eigen::VectorXd effect_sigma;         ///< their 1-sigma in the pooled problem (the shared factors' uncertainty included)
  double nominal_rate_mrad_s = 0.0;     ///< |omega'| with the file's rocket
  double pooled_rate_mrad_s = 0.0;      ///< |omega'| with the pooled rocket
  double rms_mrad = 0.0;                ///< weighted residual RMS in the pooled problem
  Eigen::VectorXd own;                  ///< the shared factors from this flight alone
  Eigen::VectorXd own_sigma;
  double chi2 = 0.0;                    ///< (own - mean)' S_i (own - mean), K dof
  bool odd = false;                     ///< named by the homogeneity test
};

struct PoolShared {
  std::string name;           ///< factor name, e.g. "joint_stiffness"
  double value = 1.0;         ///< factor on the rocket file's value (1.01 = 1% more)
  double sigma = 0.0;
  double prior_sigma = 0.0;   ///< the rocket file's tolerance used as prior (0: none)
};

struct PoolResult {
  Rocket rocket;                         ///< the rocket file's rocket
  std::string rocket_source;
  std::vector<PoolShared> shared;
  std::vector<std::string> per_flight;         ///< the per-flight effects' names, catalog order
  std::vector<std::string> per_flight_params;  ///< their parameters' names (with units), e.g. "bias_pitch_mrad"
  Eigen::MatrixXd covariance;            ///< of the shared factors
  Eigen::MatrixXd correlation;
  std::vector<PoolFlight> flights;       ///< the pooled flights, in input order
  std::vector<std::pair<std::string, std::string>> failed;  ///< path, one-line error
  double homogeneity_chi2 = 0.0;
  int homogeneity_dof = 0;
  double homogeneity_p = 1.0;
  double flag_chi2 = 0.0;                ///< a flight is named above this chi2 (K dof)
  std::vector<std::string> odd_flights;  ///< paths of the named flights, in input order
  int outer_iterations = 0;
  int solver_iterations = 0;             ///< Ceres iterations, all passes
  std::string linear_solver;             ///< the Ceres linear solver used
  PoolLargeMotion large_motion;

  /// The rocket with the pooled factors applied and their sigmas as its tolerances (the other
  /// tolerances kept): what --write-rocket writes.
  Rocket pooled_rocket() const;
};

/// Pool the flights. Flights whose record or first fit fails are recorded in `failed` and
/// left out. Throws ModelError for a share list that makes no sense (empty, repeated, unknown
/// index) or a per-flight effect that is not one of per_flight_effects() or repeated, and FitError when fewer flights than shared factors remain or the solve fails.
PoolResult pool_flights(const std::vector<PoolInput>& flights, const Rocket& rocket, const std::string& rocket_source,
                        const PoolOptions& options);

/// The archive as batch walks it (INPUT folders, manifests, files: collect_flights), every
/// flight read, then pool_flights. One rocket for all: `rocket` (a preset or a path) when not
/// empty, else the one the flights name; two different ones throw ModelError naming a flight of
/// each. Unreadable files go to `failed` (before the flights whose fit failed); none readable
/// throws InputError.
PoolResult pool_archive(const std::vector<std::string>& inputs, const std::string& rocket, const PoolOptions& options);

}  // namespace lever
