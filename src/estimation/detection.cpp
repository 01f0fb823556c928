// Detection limits and the Cramer-Rao covariance; derivation in docs/plan.md §1-§2.
#include "lever/estimation/detection.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <boost/math/distributions/chi_squared.hpp>
#include <boost/math/distributions/fisher_f.hpp>
#include <boost/math/distributions/non_central_chi_squared.hpp>
#include <boost/math/distributions/non_central_f.hpp>
#include <Eigen/Dense>
#include <fmt/format.h>

#include "lever/errors.hpp"

namespace lever {

namespace {

double test_level(const DetectionCriterion& c) {
  if (!(c.significance > 0.0 && c.significance < 1.0))
    throw std::invalid_argument(fmt::format("significance must be between 0 and 1 (got {})", c.significance));
  if (c.candidates < 0) throw std::invalid_argument("the selection round needs at least one candidate");
  if (!(c.power > 0.0 && c.power < 1.0))
    throw std::invalid_argument(fmt::format("power must be between 0 and 1 (got {})", c.power));
  return c.significance / (c.candidates > 0 ? c.candidates : selection_candidates());
}

int denominator_dof(int n, int p1) {
  if (n - p1 < 1)
    throw FitError(fmt::format("{} samples leave no degrees of freedom for a model of {} parameters", n, p1));
  return n - p1;
}

}  // namespace

double detection_critical_value(int q, int n, int p1, const DetectionCriterion& criterion) {
  const double level = test_level(criterion);
  if (criterion.noise_known) {
    const boost::math::chi_squared_distribution<double> chi2(q);
    return boost::math::quantile(boost::math::complement(chi2, level));
  }
  const int d2 = denominator_dof(n, p1);
  const boost::math::fisher_f_distribution<double> f(q, d2);
  double critical = boost::math::quantile(boost::math::complement(f, level));
  if (criterion.require_bic) {
    // BIC1 < BIC0  <=>  RSS0 / RSS1 > n^(q/n)  <=>  F > (n^(q/n) - 1) (n - p1) / q.
    const double bic_f = (std::pow(static_cast<double>(n), static_cast<double>(q) / n) - 1.0) * d2 / q;
    critical = std::max(critical, bic_f);
  }
  return critical;
}

double detection_power(double lambda, int q, int n, int p1, const DetectionCriterion& criterion) {
  const double critical = detection_critical_value(q, n, p1, criterion);
  if (lambda <= 0.0) {
    if (criterion.noise_known) {
      return boost::math::cdf(boost::math::complement(boost::math::chi_squared_distribution<double>(q), critical));
    }
    return boost::math::cdf(boost::math::complement(boost::math::fisher_f_distribution<double>(q, n - p1), critical));
  }
  if (criterion.noise_known) {
    const boost::math::non_central_chi_squared_distribution<double> d(q, lambda);
    return boost::math::cdf(boost::math::complement(d, critical));
  }
  const boost::math::non_central_f_distribution<double> d(q, denominator_dof(n, p1), lambda);
  return boost::math::cdf(boost::math::complement(d, critical));
}

double required_noncentrality(int q, int n, int p1, const DetectionCriterion& criterion) {
  // The power grows monotonically with lambda: bracket, then bisect (to 1e-10 relative).
  double lo = 0.0, hi = 1.0;
  while (detection_power(hi, q, n, p1, criterion) < criterion.power) {
    lo = hi;
    hi *= 2.0;
    if (hi > 1e12) throw FitError("detection power cannot be reached (too few degrees of freedom)");
  }
  for (int it = 0; it < 200 && hi - lo > 1e-10 * hi; ++it) {
    const double mid = 0.5 * (lo + hi);
    (detection_power(mid, q, n, p1, criterion) < criterion.power ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

bool DetectionLimit::finite() const { return std::isfinite(value); }


namespace {

DetectionLimit limit_of(const Rocket& rocket, const FitSamples& samples, const ExtendedModel& current,
                        const DetectionContext& context, double noise_mrad, Effect effect,
                        const DetectionCriterion& criterion) {
  const EffectInfo& info = effect_info(effect);
  DetectionLimit out;
  out.effect = effect;
  out.effect_name = info.name;
  const auto q = static_cast<int>(info.params.size());
  if (q == 0) {
    out.value = out.best_direction_value = std::numeric_limits<double>::quiet_NaN();
    out.note = "no parameter to linearize";
    return out;
  }
  out.unit = info.params.front().unit;
  if (q == 1) {
    out.parameter = info.params.front().name;
  } else {
    std::string names;
    for (const EffectParam& p : info.params) names += (names.empty() ? "" : ", ") + p.name;
    out.parameter = "|(" + names + ")|";
  }

  std::vector<Effect> with = context.effects;
  with.push_back(effect);
  const ExtendedModel model(rocket, with);
  const Eigen::VectorXd theta = carry_over(current, context.theta, model);
  const Eigen::MatrixXd J = extended_jacobian(model, samples, theta);
  std::vector<Eigen::Index> mine, others;
  for (int i = 0; i < model.num_params(); ++i)
    (model.params()[static_cast<std::size_t>(i)].effect == static_cast<int>(effect) ? mine : others).push_back(i);
  const Eigen::MatrixXd X = J(Eigen::all, mine);
  const Eigen::MatrixXd B = J(Eigen::all, others);
  // docs/plan.md §2: only the part of the signature the current model cannot absorb is seen.
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(B);
  const Eigen::MatrixXd X_perp = X - B * qr.solve(X);
  const Eigen::MatrixXd M = X_perp.transpose() * X_perp;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(M);
  const double scale = (X.transpose() * X).trace();

  const int n = static_cast<int>(samples.size());
  const int p1 = model.num_params();
  out.critical = detection_critical_value(q, n, p1, criterion);
  out.noncentrality = required_noncentrality(q, n, p1, criterion);
  const double needed = out.noncentrality * noise_mrad * noise_mrad;
  auto magnitude = [&](double eigenvalue) {
    return eigenvalue > 1e-12 * scale ? std::sqrt(needed / eigenvalue) : std::numeric_limits<double>::infinity();
  };
  out.value = magnitude(eig.eigenvalues()(0));
  out.best_direction_value = magnitude(eig.eigenvalues()(q - 1));
  out.worst_direction = eig.eigenvectors().col(0);
  if (out.worst_direction.sum() < 0) out.worst_direction = -out.worst_direction;  // a fixed sign: same bytes
  if (!out.finite()) out.note = "the current model absorbs its signature: not detectable on this sampling";
  return out;
}

}  // namespace

std::vector<DetectionLimit> detection_limits(const Rocket& rocket, const FitSamples& samples,
                                             const DetectionContext& context, double noise_mrad,
                                             const std::vector<Effect>& candidates,
                                             const DetectionCriterion& criterion) {
  if (!(std::isfinite(noise_mrad) && noise_mrad > 0.0))
    throw std::invalid_argument(fmt::format("noise sigma must be a positive number of mrad (got {})", noise_mrad));
  const ExtendedModel current(rocket, context.effects);
  if (context.theta.size() != current.num_params())
    throw std::invalid_argument("detection limits: parameter vector does not match the current model");
  std::vector<DetectionLimit> out;
  for (Effect e : candidates) {
    if (std::find(context.effects.begin(), context.effects.end(), e) != context.effects.end()) continue;
    out.push_back(limit_of(rocket, samples, current, context, noise_mrad, e, criterion));
  }
  return out;
}

int selection_candidates(const std::vector<Effect>& pool) {
  int m = 0;
  for (const EffectInfo& e : effect_catalog()) {
    const bool in_pool = pool.empty() || std::find(pool.begin(), pool.end(), e.effect) != pool.end();
    m += (in_pool && !e.params.empty()) ? 1 : 0;
  }
  return m;
}

std::vector<DetectionLimit> detection_limits_after(const Rocket& rocket, const FitSamples& samples,
                                                   const DiagnoseResult& result, const DiagnoseOptions& options) {
  const ExtendedFit& last = result.final_step().fit;
  std::vector<Effect> untried;
  for (const EffectInfo& e : effect_catalog()) {
    const bool in_pool = options.candidates.empty() ||
                         std::find(options.candidates.begin(), options.candidates.end(), e.effect) != options.candidates.end();
    const bool named = std::find(last.effects.begin(), last.effects.end(), e.effect) != last.effects.end();
    if (in_pool && !named && !e.params.empty()) untried.push_back(e.effect);
  }
  if (untried.empty() || last.n - last.p < 2) return {};
  DetectionCriterion criterion;
  criterion.significance = options.significance;
  criterion.candidates = static_cast<int>(untried.size());
  return detection_limits(rocket, samples, {last.effects, last.theta}, last.noise_mrad, untried, criterion);
}

Matrix6 cramer_rao_covariance(const TwoBodyModel& model, const FitSamples& samples, double pitch_noise_mrad,
                              double yaw_noise_mrad) {
  if (!(pitch_noise_mrad > 0.0 && yaw_noise_mrad > 0.0))
    throw std::invalid_argument("noise sigma must be a positive number of mrad");
  const Eigen::MatrixXd J = stacked_influence(model, samples);
  const auto np = static_cast<Eigen::Index>(samples.pitch.size());
  Eigen::VectorXd w(J.rows());
  w.head(np).setConstant(1.0 / (pitch_noise_mrad * pitch_noise_mrad));
  w.tail(J.rows() - np).setConstant(1.0 / (yaw_noise_mrad * yaw_noise_mrad));
  const Matrix6 info = J.transpose() * w.asDiagonal() * J;
  // Column scaling makes the rank test independent of the parameters' units.
  const Params d = info.diagonal().cwiseMax(std::numeric_limits<double>::min()).cwiseSqrt().cwiseInverse();
  const Matrix6 scaled = d.asDiagonal() * info * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Matrix6> eig(scaled);
  if (samples.size() < static_cast<std::size_t>(kNumParams) || eig.eigenvalues()(0) < 1e-13 * eig.eigenvalues()(5)) {
    const Params v = eig.eigenvectors().col(0);
    std::string combo;
    for (int j = 0; j < kNumParams; ++j)
      if (std::abs(v(j)) > 0.1) combo += fmt::format("{}{:+.2f} {}", combo.empty() ? "" : " ", v(j), param_names()[static_cast<std::size_t>(j)]);
    throw FitError(fmt::format("{} samples do not determine the six parameters (unidentifiable: {})", samples.size(), combo));
  }
  return d.asDiagonal() * scaled.inverse() * d.asDiagonal();
}

}  // namespace lever
