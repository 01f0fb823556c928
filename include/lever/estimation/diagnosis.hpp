#pragma once
// What a diagnosis is, as a typed value: its options, every step's fit and tests, the verdict,
// the data-quality findings and the headline with its credible models. The workflow that makes
// it is discrepancy.hpp's, the headline's arithmetic headline.hpp's; the views (text, JSON,
// page, Python, batch) read only this. docs/diagnose.md.

#include <optional>
#include <string>
#include <vector>

#include "lever/estimation/extended_fit.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/estimation/goal.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/estimation/plausibility.hpp"
#include "lever/estimation/residual_tests.hpp"
#include "lever/estimation/stats.hpp"
#include "lever/model/effects.hpp"

namespace lever {

/// A model is credible when its BIC is within this of the best one's (Occam's window: a
/// Bayes factor above e^3 = 20, "strong" evidence, Kass & Raftery 1995, is needed to drop it).
inline constexpr double kCredibleBic = 6.0;
/// Two explanations are equivalent on a record when their BICs at equal numbers of parameters
/// differ by less than this (a Bayes factor below e, "not worth more than a bare mention"):
/// an RSS ratio below exp(2 / n) (docs/diagnose.md §L).
inline constexpr double kEquivalentBic = 2.0;

/// Why a model outside the credible set is reached by the headline's sigma (headline.cpp `cover`).
enum class CoverReason {
  kNone,      ///< a credible model
  kUnscored,  ///< credible by the closed form's score; the nonlinear simulation could not score it
  kRefused,   ///< an effect at an implausible value, refused as an explanation ("Physical ranges")
  kUnseen,    ///< an effect the selection did not name that fits within kEquivalentBic of the best
  kLookalike, ///< the closed form's equivalent of a credible model, parted from it by the large-motion score
};

/// One credible model's mallaunch rate.
struct ModelHeadline {
  std::vector<Effect> effects;     ///< catalog order; outliers are not an effect of the model
  std::vector<std::string> names;  ///< their catalog names, "outliers" last when samples were left out
  double bic = 0.0;
  /// The BIC the weights and the window use: `bic`, or for an unexplained record the BIC of
  /// n / kappa effectively independent samples (kappa: the residual's variance inflation).
  double evidence_bic = 0.0;
  double weight = 0.0;             ///< exp(-d evidence_bic / 2), normalised over the credible set
  RateVector vibration;            ///< H_perp / I_T of the Eq. (6) state under this model
  TransverseRate total;            ///< every source of momentum at EOG
  bool coloured = false;           ///< the sigma is the coloured-residual (sandwich) one
  CoverReason cover_reason = CoverReason::kNone;  ///< set for the members of Headline::covered
};

/// The headline: what diagnose reports as the mallaunch rate.
struct Headline {
  std::vector<ModelHeadline> models;  ///< the credible set, lowest BIC first
  /// The model-averaged vibration-induced rate and total rate: the magnitudes of the mixture
  /// vectors below (sources' "vibration" and `total`) with their propagated sigmas, so that the
  /// headline's number and its source row are one number.
  double rate_mrad_s = 0.0, rate_sigma_mrad_s = 0.0;
  double total_rate_mrad_s = 0.0, total_sigma_mrad_s = 0.0;
  /// The averaged total as a vector and the averaged sources (a source a model lacks counts as
  /// zero there), each with the mixture's covariance.
  RateVector total;
  std::vector<RateSource> sources;
  /// The goal decision on the total, from the mixture of the credible models' totals with
  /// their weights (headline_goal; diagnose_headline fills it with DiagnoseOptions::goal).
  GoalAssessment goal;
  /// False when two credible models' totals differ by more than their combined sigma, or a
  /// model is covered (below).
  bool determined = true;
  /// Models outside the credible set whose totals the sigma is widened to reach (headline.cpp
  /// `cover`; docs/diagnose.md §M and "Physical ranges"): candidates credible by the closed
  /// form's own score that the nonlinear simulation could not score, refused readings (an
  /// effect at an implausible value) and unseen readings (an effect the last selection round
  /// tried and did not name) whose evidence is within kEquivalentBic of the best credible
  /// model's, and under large motion the closed form's look-alikes of a credible model that
  /// the simulation's score put outside the window. The goal decision counts each as likely
  /// as the best model, an unseen reading and a look-alike by their own evidence (the best's
  /// weight times the Bayes factor).
  std::vector<ModelHeadline> covered;
  /// The verdict is unexplained: the models are incomplete, their sigmas are the
  /// coloured-residual ones (floored at the white ones).
  bool incomplete_model = false;
  /// The final residual's variance inflation kappa = 1 + 2 sum_k (1 - k/(K+1)) rho_k (1 when
  /// the verdict is not unexplained): n / kappa samples carry the evidence.
  double kappa = 1.0;
  /// The closed form's error at each candidate model's estimate, as a chi-square in units of
  /// its noise, the largest over the candidates (linearisation.hpp; 0 when nothing is named).
  /// Above kLargeMotionChi2 every model's fit, BIC and rate are scored against the nonlinear
  /// simulation: defect-corrected where the correction settles, else by the simulation's own
  /// residual, the best kNonlinearFits refitted by output error (nonlinear_fit.hpp). Its domain:
  /// a linearisation error while that is a perturbation; far beyond (1e5 and up) it says only
  /// that the closed form failed at some candidate's estimate (docs/diagnose.md §M).
  double large_motion_chi2 = 0.0;
  bool large_motion_corrected = false;
  /// Candidates scored on the output-error fit of the nonlinear simulation (nonlinear_fit.hpp)
  /// because the defect correction did not settle; candidates for which neither fit could be
  /// made (kept with their closed-form fit; the record is then not determined and the sigma
  /// reaches their totals).
  int large_motion_nonlinear_fits = 0;
  int large_motion_unresolved = 0;
  /// The selection's own model (the verdict's effects) and its BIC as scored here. With the
  /// large-motion correction another model can score better than the one the closed-form
  /// selection chose; the views then say so (NaN when its fit failed).
  std::vector<std::string> selected_names;
  double selected_bic = 0.0;
};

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
  /// Their fits, in the same order (an empty fit where one failed): the selection's model
  /// plus each untried effect, which the headline scores again for a momentum carrier.
  std::vector<ExtendedFit> rejected_fits;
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
  /// The refused candidates' own fits (the round's model plus the effect, on that round's
  /// samples), one per refusal, in the same order: the readings the headline covers where the
  /// record prefers them (docs/diagnose.md "Physical ranges").
  struct RefusedReading {
    std::vector<Effect> effects;
    ExtendedFit fit;
  };
  std::vector<RefusedReading> refused_readings;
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

}  // namespace lever
