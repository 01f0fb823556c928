#pragma once
// The headline of a diagnosis: the mallaunch rate under every model the record finds credible,
// each with its BIC weight, and their average with the between-model spread in its sigma
// (docs/diagnose.md §M "The headline under model uncertainty"). The physics of each
// model's rate is mallaunch.hpp's: H_perp / I_T right after EOG, split by source.

#include <string>
#include <vector>

#include "lever/estimation/diagnosis.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/model/effects.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

/// The defect chi-square above which the credible models are scored against the nonlinear
/// simulation (docs/diagnose.md §M "Large motion"): the closed form's error could then move a
/// BIC by more than 1, a sixth of the window.
inline constexpr double kLargeMotionChi2 = 1.0;

/// Under large motion, at most this many effects' subsets are scored against the nonlinear
/// simulation (docs/diagnose.md §M): the selection's and the closest significant others (2^5
/// candidates at most). The closed form scores every significant effect's subsets.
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

/// The goal assessment of a headline's total: the weighted mixture of its credible models'
/// total rate vectors, each with its covariance (stats::exceedance_probability,
/// stats::magnitude_interval).
GoalAssessment headline_goal(const Headline& headline, const GoalSpec& spec);

/// The headline of a finished diagnosis: every subset, up to the selected size, of the effects
/// that were significant in any round of the selection is fitted to the samples the final
/// model used (so the credible set does not depend on the order in which effects entered),
/// scored by BIC and averaged. The base model's entry is the plain fit's own (lever-fit's
/// weighted fit and sigma, estimation/fit.hpp) with the base extended fit's BIC, so that a
/// record on which nothing is named reports exactly what lever-fit reports.
Headline diagnose_headline(const Rocket& rocket, const DiagnoseResult& result, const DiagnoseOptions& options);

}  // namespace lever
