#pragma once
// Least-squares estimation of the six two-body parameters from optical-lever data (the seed
// paper's second approach, "fit the optical lever data with the two-body solution in a
// least-squares sense"). Method, weighting and uncertainty model: docs/fitting.md.
//
// Units: every public quantity here is in "display units", mrad for the angles and the
// misalignment and mrad/s for the rates (Param order of two_body.hpp), times in ms on the
// file's clock or s after EOG as named. The model itself (TwoBodyModel) works in SI; since all
// six parameters scale by the same factor 1000, the influence matrix is the same in both.

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "lever/estimation/stats.hpp"  // chi2_sf and t95 used to live here
#include "lever/io/lever_csv.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

/// Display unit of each parameter ("mrad" or "mrad/s"), Param order.
const std::array<std::string, kNumParams>& param_units();

/// Index of a parameter name of param_names() ("theta_n0", ...), or -1.
int param_index(std::string_view name);

/// SI parameters (rad, rad/s) to display units (mrad, mrad/s) and back.
Params to_display(const Params& si);
Params to_si(const Params& display);

/// Robust loss applied per sample (per residual block).
enum class LossKind { kSquared, kHuber, kCauchy };
struct LossSpec {
  LossKind kind = LossKind::kSquared;
  double scale_mrad = 0.0;  ///< S of huber:S / cauchy:S, in mrad of residual
  std::string str() const;  ///< "none", "huber:0.3", ...
};

/// Parse "huber:S", "cauchy:S" (S > 0 in mrad) or "none". Throws std::invalid_argument
/// with a one-line message naming the problem.
LossSpec parse_loss(std::string_view text);

/// Parse "NAME=VALUE" of --fix (NAME from param_names(), VALUE in display units).
/// Throws std::invalid_argument with a one-line message.
std::pair<int, double> parse_fix(std::string_view text);

/// The samples a fit uses, both channels, times relative to EOG.
struct ChannelSamples {
  std::vector<double> t_s;         ///< (time_ms - t_eog_ms) / 1000, increasing
  std::vector<double> time_ms;     ///< on the file's clock (for residual output)
  std::vector<double> value_mrad;  ///< measured nose angle
  std::vector<int> line;           ///< source line (0 when synthetic)
  std::size_t size() const { return t_s.size(); }
};

struct FitSamples {
  ChannelSamples pitch;  ///< Theta_n
  ChannelSamples yaw;    ///< Psi_n
  double t_eog_ms = 0.0;
  std::size_t size() const { return pitch.size() + yaw.size(); }
};

/// The samples of a record, times relative to its t_eog; with t_max_ms, only samples with
/// time_ms - t_eog_ms <= t_max_ms (the fit window, measured from EOG).
FitSamples select_samples(const LeverRecord& record, std::optional<double> t_max_ms = {});

/// Synthetic samples from plain vectors (times in ms after EOG; t_eog = 0): tests, benchmarks.
FitSamples make_samples(const std::vector<double>& pitch_time_ms, const std::vector<double>& pitch_mrad,
                        const std::vector<double>& yaw_time_ms, const std::vector<double>& yaw_mrad);

/// Thresholds of the identifiability rule (docs/fitting.md §3, "When a record is refused").
/// A record that breaks one is refused (FitError, exit 4) before any number is reported.
struct IdentifiabilityLimits {
  /// Residual degrees of freedom (samples minus free parameters) needed when a noise is
  /// estimated: with fewer the estimated sigma is itself uncertain by more than 40%
  /// (relative standard error sqrt(1/(2 dof))) and the 95% t factor exceeds 3.2.
  int min_residual_dof = 3;
  /// Scaled condition number of J'J above which the data cannot separate some parameters:
  /// a relative error of 1e-16 in the data (rounding) moves them by 1e-4 of their size.
  double max_condition_number = 1e12;
  /// A headline 1-sigma above these means the data do not determine that parameter: no
  /// physical value is that large (the linearised model holds for angles of a few tens of
  /// mrad; a nose rate of 10 rad/s would turn the nose by 0.1 rad within one bending period).
  double max_angle_sigma_mrad = 100.0;     ///< Theta_n0, Psi_n0, alpha_y, alpha_z
  double max_rate_sigma_mrad_s = 10000.0;  ///< dTheta_n0, dPsi_n0
  /// With every parameter free, the record must span at least one period of the slowest
  /// bending mode seen from the ground (the bending carries the rates apart from the
  /// misalignment's drift), and a single channel at least one spin period (only the spin
  /// turns the bending plane through the channel that is missing).
  bool require_bending_period = true;
};

struct FitOptions {
  /// Parameters held at a value (display units); the others are estimated.
  std::array<std::optional<double>, kNumParams> fixed{};
  LossSpec loss{};
  /// Per-channel noise (1-sigma, mrad). Unset: estimated from the residuals of a first fit.
  std::optional<double> pitch_noise_mrad;
  std::optional<double> yaw_noise_mrad;
  int max_iterations = 50;
  double whiteness_level = 0.05;         ///< Ljung-Box test size
  double ill_conditioning_limit = 1e8;   ///< warn above this condition number of J'J
  /// A channel whose noise is estimated needs at least this many residual degrees of
  /// freedom (samples minus its share of the parameters); otherwise the pooled estimate.
  double min_channel_dof = 4.0;
  IdentifiabilityLimits limits{};
};

/// How a channel's noise sigma was obtained.
enum class NoiseSource { kGiven, kEstimated, kPooled, kNone };
std::string_view to_string(NoiseSource source);

/// Residual statistics of one channel (residual = data minus model).
struct ChannelFit {
  int n = 0;                           ///< samples used
  double rms_mrad = 0.0;               ///< root mean square of the residuals
  double noise_mrad = 0.0;             ///< sigma used for the weights 1/sigma
  NoiseSource noise_source = NoiseSource::kNone;
  double dof = 0.0;                    ///< n minus the channel's share of the parameters (leverage)
  std::vector<double> residual_mrad;   ///< data - model, per sample in time order
  std::vector<double> model_mrad;      ///< model at the sample times
  std::vector<double> acf;             ///< autocorrelation of the whitened residuals, lags 0..
  double acf_band = 0.0;               ///< 95% band of a white sequence's acf (stats::white_band)
  int ljung_box_lags = 0;              ///< h of the Ljung-Box statistic (0: too few samples)
  double ljung_box_q = 0.0;
  int coloured_lags = 0;               ///< lags kept in the coloured-residual correction
};

struct FitResult {
  Params value = Params::Zero();       ///< estimate, display units
  std::array<bool, kNumParams> fixed{};
  int n_samples = 0;
  int n_free = 0;
  int dof = 0;                         ///< n_samples - n_free

  /// Covariances in display units. `white`: Ceres' covariance of the whitened problem
  /// (times chi2/dof when a noise was estimated). `coloured`: the Morelli-Klein correction
  /// for autocorrelated residuals. `covariance`: the headline one (see sigma_basis).
  Matrix6 cov_white = Matrix6::Zero();
  Matrix6 cov_coloured = Matrix6::Zero();
  Matrix6 covariance = Matrix6::Zero();
  Matrix6 correlation = Matrix6::Identity();
  Params sigma_white = Params::Zero();
  Params sigma_coloured = Params::Zero();
  Params sigma = Params::Zero();       ///< headline 1-sigma (0 for fixed parameters)
  bool coloured_headline = false;      ///< true when the whiteness test rejected
  double interval_factor = 1.959964;   ///< 95% interval = value +- interval_factor * sigma

  ChannelFit pitch, yaw;
  double chi2 = 0.0;                   ///< sum of squared whitened residuals
  double variance_factor = 1.0;        ///< chi2/dof applied to the white covariance (1 if not)
  double ljung_box_q = 0.0;            ///< both channels' statistics summed
  int ljung_box_dof = 0;
  double ljung_box_p = 1.0;            ///< p-value of the whiteness test
  double whiteness_level = 0.05;       ///< the level it was taken at (FitOptions::whiteness_level)
  double condition_number = 1.0;       ///< of the whitened, column-scaled J'J (free columns)
  int iterations = 0;                  ///< Ceres iterations, all passes
  std::string covariance_algorithm;    ///< which ceres::Covariance algorithm was used
  std::vector<std::string> warnings;

  std::string_view sigma_basis() const { return coloured_headline ? "coloured" : "white"; }
};

/// The identifiability rule's checks on the sampling alone (no solve): no samples, fewer
/// samples than free parameters, too few residual degrees of freedom for a noise estimate,
/// a record shorter than one bending period, a single channel shorter than one spin period.
/// Throws FitError with a one-line reason ("7 pitch samples over 6 ms cannot determine 6
/// parameters: the record is shorter than one bending period (10.8 ms)"). fit() calls it
/// first; front ends may call it to refuse a record early.
void check_sampling(const TwoBodyModel& model, const FitSamples& samples, const FitOptions& options = {});

/// Fit the model to the samples. Applies the whole identifiability rule (check_sampling, then
/// the condition number and the sigma limits of options.limits) and throws FitError naming the
/// undetermined parameters; FitError also when the solver fails.
FitResult fit(const TwoBodyModel& model, const FitSamples& samples, const FitOptions& options = {});

/// Influence matrix of the samples, rows pitch samples then yaw samples (N x 6), evaluated
/// once per distinct instant (GEM 8: 30 instants for 47 samples).
Eigen::MatrixXd stacked_influence(const TwoBodyModel& model, const FitSamples& samples);

/// Model nose angles (mrad) at times t_s after EOG for display-unit parameters.
void model_curves(const TwoBodyModel& model, const Params& value, const std::vector<double>& t_s,
                  std::vector<double>& pitch_mrad, std::vector<double>& yaw_mrad);


}  // namespace lever
