#pragma once
// The discrepancy workflow: fit the base two-body model, locate where model and
// data disagree, name the missing physical effect from the catalog of effects.hpp by
// nested-model tests and BIC in a forward selection, add it, and show the gap shrink.
// Statistics and physics: docs/diagnose.md.

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "lever/model/effects.hpp"
#include "lever/estimation/goal.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/estimation/headline.hpp"
#include "lever/estimation/plausibility.hpp"
#include "lever/estimation/residual_tests.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

struct DiagnoseOptions {
  std::vector<Effect> candidates;  ///< empty: the whole catalog
  double significance = 0.01;      ///< level of each step's test, shared by its candidates
  int max_effects = 3;
  /// Family-wise level of the residual tests that decide the verdict (docs/diagnose.md §V):
  /// each of the m tests is taken at verdict_significance / m (Bonferroni).
  double verdict_significance = 0.01;
  double noise_mrad = 0.0;         ///< the lever's noise when known (> 0): adds a chi-square test
  GoalSpec goal;                   ///< what the headline's total is decided against (goal.hpp)
};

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

/// theta of `from` carried over by parameter name into `to`'s layout, new parameters neutral.
Eigen::VectorXd carry_over(const ExtendedFit& from, const ExtendedModel& to);

/// Fit the extended model, starting from `start` (fit units). Nonlinear parameters whose
/// effect is new (value still neutral in start) are first located on a grid (docs §G).
ExtendedFit fit_extended(const ExtendedModel& model, const FitSamples& samples, const Eigen::VectorXd& start);

/// Where and how the residuals of a fit disagree with white noise.
struct ResidualDiagnostics {
  struct Window {
    std::string channel;  ///< "pitch" or "yaw"
    double t_start_ms = 0.0, t_end_ms = 0.0;
    int samples = 0;
    double max_abs_mrad = 0.0;
  };
  struct Line {
    std::string channel;
    double frequency_hz = 0.0;
    double power = 0.0;
    double false_alarm = 1.0;
    std::string relation;  ///< the nearest model frequency combination, e.g. "bending (ground)"
  };
  double noise_mrad = 0.0;                 ///< the sigma the windows are measured in
  std::vector<Window> windows;             ///< runs of |residual| > 3 sigma
  residual_tests::TestResult ljung_box;    ///< both channels pooled
  residual_tests::TestResult runs;         ///< both channels pooled
  residual_tests::TestResult trend_pitch, trend_yaw;
  std::vector<Line> lines;                 ///< dominant residual frequencies
  /// Each channel's residual autocorrelation (lags 0..ljung_box_lags) with its 95% white band.
  stats::AutocorrelationBand acf_pitch, acf_yaw;
};

/// Residual diagnostics of a fit; `noise_mrad` > 0 overrides the fit's own sigma estimate.
ResidualDiagnostics diagnose_residuals(const Rocket& rocket, const FitSamples& samples, const ExtendedFit& fit,
                                       double noise_mrad = 0.0);

/// One residual test of the verdict (docs/diagnose.md §V).
struct ResidualCheck {
  std::string name;       ///< "whiteness", "runs", "trend", "lines", "outliers", "noise"
  double p_value = 1.0;   ///< already corrected for its own multiplicity (channels, samples)
  bool rejected = false;  ///< p_value < verdict_significance / number of checks
};

/// A sample far outside the residual scatter.
struct OutlierSample {
  std::string channel;
  double time_ms = 0.0;
  double residual_mrad = 0.0;
  double size_sigma = 0.0;  ///< |residual| / robust sigma
};

/// A significant periodogram line of the final residual, both channels merged.
struct LeftoverLine {
  double frequency_hz = 0.0;
  std::vector<std::string> channels;
  double amplitude_mrad = 0.0;  ///< largest least-squares sinusoid amplitude over its channels
  double false_alarm = 1.0;     ///< smallest over its channels, times the number of channels
  bool model_frequency = false; ///< within the resolution of a model frequency (relation)
  std::string relation;
};

struct LeftoverTrend {
  std::string channel;
  double slope_mrad_s = 0.0;
  double p_value = 1.0;
};

enum class Verdict { kComplete, kExplained, kUnexplained };
std::string verdict_name(Verdict verdict);  ///< "complete", "explained", "unexplained"

/// What the final model leaves and where (empty when the verdict is not unexplained).
struct Unexplained {
  std::vector<std::string> failed_checks;
  std::vector<LeftoverLine> lines;
  std::vector<OutlierSample> outliers;
  std::vector<LeftoverTrend> trends;
  std::vector<ResidualDiagnostics::Window> windows;
  std::vector<std::string> causes;  ///< plausible causes outside the catalog, in words
};

struct CandidateTest {
  Effect effect;
  double rss = 0.0;
  double bic = 0.0;
  double f_statistic = 0.0;
  double p_value = 1.0;
  bool significant = false;
  /// Its fit needs an estimate at or beyond a physical range: never significant, whatever
  /// its F-test and BIC (docs/diagnose.md "Physical ranges").
  std::optional<RangeRefusal> refused = std::nullopt;
};

struct DiagnoseStep {
  std::optional<Effect> added;  ///< none for the base model
  ExtendedFit fit;
  double f_statistic = 0.0;     ///< against the previous step
  double p_value = 1.0;
  std::vector<CandidateTest> candidates;  ///< the tests that chose this step's effect
};

struct DiagnoseResult {
  std::vector<DiagnoseStep> steps;          ///< steps[0] is the base model
  std::vector<std::string> effects_found;   ///< names, in the order added
  ResidualDiagnostics base_diagnostics, final_diagnostics;
  std::vector<CandidateTest> rejected;      ///< the last round's candidates (none significant)
  double c_factor = 0.0;  ///< C of the final model's rocket, from the momentum at EOG (mallaunch.hpp)
  /// The mallaunch rate: every source of momentum at EOG, under every credible model, averaged
  /// (headline.hpp, docs/diagnose.md §M).
  Headline headline;
  /// The evidence (docs/diagnose.md §V): the residual tests of the final model decide.
  Verdict verdict = Verdict::kComplete;
  std::vector<ResidualCheck> checks;
  double verdict_significance = 0.01;  ///< DiagnoseOptions::verdict_significance, family-wise
  /// The level each check is taken at (verdict_significance / number of checks): the one level
  /// every residual test of the report is judged at.
  double check_level() const {
    return checks.empty() ? verdict_significance : verdict_significance / static_cast<double>(checks.size());
  }
  Unexplained unexplained;
  /// Candidates that passed a round's tests but needed an implausible value, refused and never
  /// named (one per effect, the first round's): the verdict says which and what they wanted.
  std::vector<RangeRefusal> refusals;
  /// Other effect sets of the same size that explain the data as well (§L: BIC within 2).
  std::vector<std::vector<std::string>> alternatives;
  std::vector<double> alternative_bic;
  /// Samples named as outliers and left out of every fit after that step (§12).
  std::vector<OutlierSample> outliers;
  FitSamples samples_used;  ///< the samples the final model was fitted to
  /// The data-quality findings (diagnose_flight; docs/quality.md), the headline before and after
  /// their handling, and each finding as a warning line.
  DataQuality data_quality;
  std::vector<std::string> warnings;
  const DiagnoseStep& final_step() const { return steps.back(); }
};

DiagnoseResult diagnose(const Rocket& rocket, const FitSamples& samples, const DiagnoseOptions& options = {});

/// The typed entry for front ends (CLI, batch, Python): the record's data-quality checks and
/// their handling (quality.hpp), its samples after its t_eog diagnosed, then the fit-based checks
/// (plausibility.hpp) and, when the handling left samples out, the record as given diagnosed for
/// the headline before it. Throws InputError (naming record.source) for a rocket the model cannot use or
/// too few samples, FitError "SOURCE: fit failed: WHY" when a fit fails.
DiagnoseResult diagnose_flight(const LeverRecord& record, const Rocket& rocket, const DiagnoseOptions& options = {});

/// The verdict's residual tests on a fit (docs/diagnose.md §V), for diagnose and for tests.
std::vector<ResidualCheck> residual_checks(const FitSamples& samples, const ExtendedFit& fit,
                                           const ResidualDiagnostics& diagnostics, const DiagnoseOptions& options);

/// Isolated samples beyond the outlier limit of §12 (robust sigma, Bonferroni over samples).
std::vector<OutlierSample> find_outliers(const FitSamples& samples, const ExtendedFit& fit, double level,
                                         double noise_mrad = 0.0);

}  // namespace lever
