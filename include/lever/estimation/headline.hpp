#pragma once
// The headline of a diagnosis: the mallaunch rate under every model the record finds credible,
// each with its BIC weight, and their average with the between-model spread in its sigma
// (issue 22; docs/diagnose.md §M "The headline under model uncertainty"). The physics of each
// model's rate is mallaunch.hpp's: H_perp / I_T right after EOG, split by source.

#include <string>
#include <vector>

#include "lever/estimation/fit.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/model/effects.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

struct ExtendedFit;
struct DiagnoseResult;
struct DiagnoseOptions;

/// A model is credible when its BIC is within this of the best one's (Occam's window: a
/// Bayes factor above e^3 = 20, "strong" evidence, Kass & Raftery 1995, is needed to drop it).
inline constexpr double kCredibleBic = 6.0;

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
};

/// The headline: what diagnose reports as the mallaunch rate.
struct Headline {
  std::vector<ModelHeadline> models;  ///< the credible set, lowest BIC first
  /// The model-averaged vibration-induced rate and total rate (magnitudes): mu = sum w_i mu_i,
  /// sigma^2 = sum w_i (sigma_i^2 + (mu_i - mu)^2).
  double rate_mrad_s = 0.0, rate_sigma_mrad_s = 0.0;
  double total_rate_mrad_s = 0.0, total_sigma_mrad_s = 0.0;
  /// The averaged total as a vector and the averaged sources (a source a model lacks counts as
  /// zero there), each with the mixture's covariance.
  RateVector total;
  std::vector<RateSource> sources;
  /// False when two credible models' totals differ by more than their combined sigma.
  bool determined = true;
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

/// The defect chi-square above which the credible models are scored against the nonlinear
/// simulation (docs/diagnose.md §M "Large motion"): the closed form's error could then move a
/// BIC by more than 1, a sixth of the window.
inline constexpr double kLargeMotionChi2 = 1.0;

/// At most this many effects' subsets are scored for the headline (docs/diagnose.md §M): the
/// selection's and the closest significant others (2^5 candidates at most).
inline constexpr std::size_t kHeadlinePool = 5;

/// Under large motion, at most this many candidates whose defect correction does not settle are
/// refitted by output error on the nonlinear simulation (the best-scoring at their start; each
/// fit costs ~4 p + 15 simulations): the rest keep their start's score by the simulation.
inline constexpr std::size_t kNonlinearFits = 4;

/// kappa of a fit's residual: 1 + 2 sum_{k=1..K} (1 - k/(K+1)) rho_k per channel, the lags K
/// kept as the coloured covariance keeps them, averaged over the channels by their samples,
/// never below 1.
double residual_inflation(const ExtendedFit& fit);

/// The momentum of an extended fit at EOG: its model's transverse_rate_map over the fit's
/// linear parameters and their covariance block (`covariance` replaces fit.covariance when
/// given, e.g. the coloured one), split by source.
TransverseRate transverse_rate_of(const ExtendedModel& model, const ExtendedFit& fit,
                                  const Eigen::MatrixXd* covariance = nullptr);

/// The coloured-residual covariance of an extended fit (docs/fitting.md §2, Bartlett-weighted
/// so it is positive semi-definite), each sigma floored at the white one: (J'J)^-1 J' T J (J'J)^-1
/// per channel, with the lags kept to the last outside the white band.
Eigen::MatrixXd coloured_covariance(const ExtendedModel& model, const FitSamples& samples, const ExtendedFit& fit);

/// Average the credible models (weights from their BICs, the window kCredibleBic) into the
/// headline; `models` need not be sorted and may hold models outside the window (dropped).
Headline average_headline(std::vector<ModelHeadline> models, bool incomplete_model);

/// The headline of a finished diagnosis: every subset, up to the selected size, of the effects
/// that were significant in any round of the selection is fitted to the samples the final
/// model used (so the credible set does not depend on the order in which effects entered),
/// scored by BIC and averaged. The base model's entry is the plain fit's own (lever-fit's
/// weighted fit and sigma, estimation/fit.hpp) with the base extended fit's BIC, so that a
/// record on which nothing is named reports exactly what lever-fit reports.
Headline diagnose_headline(const Rocket& rocket, const DiagnoseResult& result, const DiagnoseOptions& options);

}  // namespace lever
