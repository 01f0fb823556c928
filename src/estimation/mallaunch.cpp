// Mallaunch rate and misalignment rate map (mallaunch.hpp; docs/two-body-model.md section 7).
#include "lever/estimation/mallaunch.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <mutex>
#include <vector>

#include <Eigen/Dense>

#include "lever/model/rocket_fingerprint.hpp"
#include "lever/recent_cache.hpp"

namespace lever {

namespace {

Eigen::Matrix2d compute_misalignment_rate_map(const TwoBodyModel& model, double span_s) {
  // Least-squares line through the alpha influence functions on a fine grid: its slope is
  // the drift of the mean axis (the spin-synchronous wobble and the bending average out).
  const int n = 401;
  std::vector<double> t(n);
  for (int i = 0; i < n; ++i) t[static_cast<std::size_t>(i)] = span_s * i / (n - 1);
  Eigen::MatrixXd hp(n, kNumParams), hy(n, kNumParams);
  model.influence(t, hp, hy);
  Eigen::MatrixXd B(n, 2);
  for (int i = 0; i < n; ++i) {
    B(i, 0) = 1.0;
    B(i, 1) = t[static_cast<std::size_t>(i)];
  }
  const auto qr = B.colPivHouseholderQr();
  Eigen::Matrix2d map;
  for (int a = 0; a < 2; ++a) {
    map(0, a) = qr.solve(hp.col(kAlphaY + a))(1);
    map(1, a) = qr.solve(hy.col(kAlphaY + a))(1);
  }
  return map;
}

/// A few recent maps. Everything the map depends on is in the key: the rocket (Eq. 5
/// geometry, Eq. 6) by its fingerprint, the thrust model by the column T_alpha of Eq. (1)
/// that carries it, and the window.
struct RateMapKey {
  std::uint64_t fingerprint = 0;
  Eigen::Matrix<double, 6, 2> thrust = Eigen::Matrix<double, 6, 2>::Zero();
  double span_s = -1.0;
  bool operator==(const RateMapKey& o) const {
    return fingerprint == o.fingerprint && span_s == o.span_s && thrust == o.thrust;
  }
};
using RateMapCache = RecentCache<RateMapKey, Eigen::Matrix2d, 8>;

/// sqrt of g' C g (first-order propagation through a covariance), or of the mean variance
/// when the gradient direction is undefined (a zero vector).
double propagated_sigma(const Eigen::Vector2d& v, const Eigen::Matrix2d& cov, double scale) {
  if (v.norm() > 0.0) {
    const Eigen::Vector2d g = scale * v / v.norm();
    return std::sqrt(std::max(0.0, g.dot(cov * g)));
  }
  return scale * std::sqrt(std::max(0.0, cov.trace() / 2.0));
}

}  // namespace

Eigen::Matrix2d misalignment_rate_map(const TwoBodyModel& model, double span_s) {
  static RateMapCache cache;
  const RateMapKey key{rocket_fingerprint(model.rocket()), model.matrices().T_alpha, std::max(span_s, 0.05)};
  if (const auto kept = cache.find(key)) return *kept;
  const Eigen::Matrix2d map = compute_misalignment_rate_map(model, key.span_s);
  cache.remember(key, map);
  return map;
}

RateVector rate_vector(const Eigen::Vector2d& rate_mrad_s, const Eigen::Matrix2d& covariance) {
  RateVector v;
  v.rate_mrad_s = rate_mrad_s;
  v.covariance = covariance;
  v.magnitude_mrad_s = rate_mrad_s.norm();
  v.sigma_mrad_s = propagated_sigma(rate_mrad_s, covariance, 1.0);
  return v;
}

TransverseRate transverse_rate(const Eigen::MatrixXd& map, const Eigen::VectorXd& value,
                               const Eigen::MatrixXd& covariance, const std::vector<std::string>& source_of) {
  TransverseRate t;
  t.total = rate_vector(map * value, map * covariance * map.transpose());
  // Each named source from its own columns, in the order the columns first name them.
  std::vector<std::string> names;
  for (const std::string& s : source_of)
    if (!s.empty() && std::find(names.begin(), names.end(), s) == names.end()) names.push_back(s);
  for (const std::string& name : names) {
    Eigen::MatrixXd part = Eigen::MatrixXd::Zero(map.rows(), map.cols());
    for (Eigen::Index c = 0; c < map.cols(); ++c)
      if (source_of[static_cast<std::size_t>(c)] == name) part.col(c) = map.col(c);
    t.sources.push_back({name, rate_vector(part * value, part * covariance * part.transpose())});
  }
  return t;
}

Mallaunch mallaunch(const TwoBodyModel& model, const Params& value, const Matrix6& cov, const Eigen::Matrix2d& A) {
  Mallaunch m;
  m.c_factor = model.momentum_c_factor();
  m.precession_share = model.precession_share();
  m.c_factor_paper = model.c_factor_paper_formula();
  // The momentum at EOG through Eq. (6): the base model's only source is the vibration.
  const Eigen::Matrix<double, 2, kNumParams> M = eog_transverse_rate_map(model.rocket());
  m.total = transverse_rate(M, value, cov, std::vector<std::string>(kNumParams, "vibration"));
  const RateVector& r = m.total.total;
  m.rate_pitch_mrad_s = r.rate_mrad_s(0);
  m.rate_yaw_mrad_s = r.rate_mrad_s(1);
  m.sigma_pitch_mrad_s = std::sqrt(std::max(0.0, r.covariance(0, 0)));
  m.sigma_yaw_mrad_s = std::sqrt(std::max(0.0, r.covariance(1, 1)));
  m.magnitude_mrad_s = r.magnitude_mrad_s;
  m.sigma_mrad_s = r.sigma_mrad_s;
  // The misalignment's drift of the mean axis, A alpha, with covariance A C_alpha A'.
  const Eigen::Vector2d alpha(value(kAlphaY), value(kAlphaZ));
  const Eigen::Vector2d drift = A * alpha;
  m.misalignment_pitch_mrad_s = drift(0);
  m.misalignment_yaw_mrad_s = drift(1);
  m.misalignment_mrad_s = drift.norm();
  const Eigen::Matrix2d Caa = cov.block<2, 2>(kAlphaY, kAlphaY);
  const Eigen::Matrix2d Cd = A * Caa * A.transpose();
  m.misalignment_sigma_mrad_s = propagated_sigma(drift, Cd, 1.0);
  return m;
}

GoalAssessment assess_goal(const RateVector& total, const GoalSpec& spec) {
  const stats::PlanarEstimate e{total.rate_mrad_s, total.covariance, 1.0};
  return assess_goal(std::span<const stats::PlanarEstimate>(&e, 1), spec);
}

Mallaunch mallaunch(const TwoBodyModel& model, const Params& value, const Matrix6& cov) {
  return mallaunch(model, value, cov, misalignment_rate_map(model));
}

}  // namespace lever
