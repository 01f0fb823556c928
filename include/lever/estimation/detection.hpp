#pragma once
// Detection limits: the smallest size of each catalog effect that
// a record — or a planned sampling — would have detected with a given power by the forward
// selection of discrepancy.hpp, and the Cramer-Rao covariance of the six base parameters.
// Method and derivation: docs/plan.md §1-§2.
//
// Linearization: near its neutral value an effect with parameters beta (q of them) changes
// the samples by X beta, X = d(samples)/d(beta) at the current model. The part of X the current
// model can absorb is removed (X_perp = (1 - P_J) X, J the current model's Jacobian), and the
// nested-model test of the selection sees the noncentrality lambda = beta' X_perp' X_perp beta /
// sigma^2. The limit is the |beta| at which the test's power reaches the goal.

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "lever/estimation/diagnosis.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/model/effects.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

/// The selection rule whose power is computed (docs/diagnose.md §S): a candidate is named when
/// its F-test p-value is below significance / candidates (Bonferroni over the round's
/// untried candidates) and it lowers the BIC.
struct DetectionCriterion {
  double significance = 0.01;
  int candidates = 0;            ///< Bonferroni divisor; 0: selection_candidates(), the whole catalog
  double power = 0.9;
  bool noise_known = false;      ///< chi-square test with the given sigma instead of the F-test
  bool require_bic = true;       ///< the BIC condition of the selection (F-test only)
};

/// The critical value of the test statistic for q added parameters and n samples of which
/// p1 are fitted by the larger model: the F quantile at 1 - level (or the chi-square quantile
/// when the noise is known), raised to the BIC condition's F when that is stricter.
double detection_critical_value(int q, int n, int p1, const DetectionCriterion& criterion);

/// The noncentrality lambda at which P(statistic > critical) = criterion.power, for the
/// noncentral F(q, n - p1, lambda) (or noncentral chi-square(q, lambda) when noise_known).
double required_noncentrality(int q, int n, int p1, const DetectionCriterion& criterion);

/// The probability that the test rejects at noncentrality lambda (its power).
double detection_power(double lambda, int q, int n, int p1, const DetectionCriterion& criterion);

struct DetectionLimit {
  Effect effect{};
  std::string effect_name;
  /// The parameter whose deviation from neutral is limited: the effect's parameter, or for a
  /// two-component effect "|(a, b)|", the magnitude of the vector.
  std::string parameter;
  std::string unit;
  /// Deviation from the neutral value detected with the criterion's power in every direction
  /// of the effect's parameters (the worst direction); +inf when the current model absorbs the
  /// effect completely, NaN when the effect has no parameter to linearize.
  double value = 0.0;
  double best_direction_value = 0.0;  ///< the same in the most visible direction
  Eigen::VectorXd worst_direction;    ///< unit vector in the effect's parameters
  double noncentrality = 0.0;         ///< lambda needed
  double critical = 0.0;              ///< critical value of the statistic
  std::string note;                   ///< why there is no finite limit, when there is none
  bool finite() const;
};

/// The current model a limit is computed against: its effects and parameter values in fit
/// units (effects.hpp; the six base parameters first, then the effects' parameters).
struct DetectionContext {
  std::vector<Effect> effects;  ///< effects already in the model (none: the base model)
  Eigen::VectorXd theta;        ///< ExtendedModel(rocket, effects) layout
};

/// Detection limits of `candidates` (effects already in the context are skipped) for the
/// sampling of `samples` (their values are not used) and noise sigma `noise_mrad`.
std::vector<DetectionLimit> detection_limits(const Rocket& rocket, const FitSamples& samples,
                                             const DetectionContext& context, double noise_mrad,
                                             const std::vector<Effect>& candidates,
                                             const DetectionCriterion& criterion);

/// The limits `diagnose` reports after a flight (docs/plan.md §2): for every candidate it did
/// not name, against its final model with its estimated noise, at its significance with the
/// Bonferroni divisor of its last round (the candidates with a parameter not yet named).
std::vector<DetectionLimit> detection_limits_after(const Rocket& rocket, const FitSamples& samples,
                                                   const DiagnoseResult& result, const DiagnoseOptions& options);

/// The number of catalog effects the forward selection tests in its first round (those with a
/// parameter; a data defect such as outliers is handled outside the rounds).
int selection_candidates(const std::vector<Effect>& pool = {});

/// Cramer-Rao covariance (display units) of the six base parameters for white noise of
/// sigma pitch_noise_mrad / yaw_noise_mrad per sample: (J' W J)^-1 with J the closed-form
/// influence matrix. Throws FitError naming the unidentifiable combination when J' W J is
/// singular.
Matrix6 cramer_rao_covariance(const TwoBodyModel& model, const FitSamples& samples, double pitch_noise_mrad,
                              double yaw_noise_mrad);

}  // namespace lever
