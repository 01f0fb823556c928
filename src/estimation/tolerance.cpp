// Rocket tolerances propagated into the estimates and the mallaunch rate (tolerance.hpp).
#include "lever/estimation/tolerance.hpp"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/model/rocket_factors.hpp"

namespace lever {

namespace {

/// The relative step of the central differences: the tangent at the file's value (the model is
/// smooth in every factor; the truncation error, O(step^2), is far below the fits' rounding).
constexpr double kStep = 1e-4;

/// The fit and its vibration rate with the rocket's factor i at (1 + step).
struct Moved {
  Params value;
  Eigen::Vector2d rate;
  double magnitude;
};

Moved refit(const TwoBodyModel& model, int i, double step, const FitSamples& samples, const FitOptions& fixed_weights,
            const FitResult& base, const Eigen::Matrix2d& rate_map) {
  const TwoBodyModel moved(scale_rocket_factor(model.rocket(), i, 1.0 + step));
  const FitResult f = fit(moved, samples, fixed_weights);
  // The rate map only feeds the misalignment's drift, not the vibration rate used here.
  const Mallaunch m = mallaunch(moved, f.value, base.covariance, rate_map);
  return {f.value, Eigen::Vector2d(m.rate_pitch_mrad_s, m.rate_yaw_mrad_s), m.magnitude_mrad_s};
}

}  // namespace

RocketUncertainty propagate_tolerances(const TwoBodyModel& model, const FitSamples& samples,
                                       const FitOptions& options, const FitResult& base,
                                       const Mallaunch& base_rate) {
  RocketUncertainty u;
  u.sigma_data = base.sigma;
  u.rate_sigma_data_mrad_s = base_rate.sigma_mrad_s;
  // The refits keep the weights of the base fit: only the rocket moves, not the noise model.
  FitOptions fixed_weights = options;
  fixed_weights.pitch_noise_mrad = base.pitch.noise_mrad > 0.0 ? std::optional(base.pitch.noise_mrad) : std::nullopt;
  fixed_weights.yaw_noise_mrad = base.yaw.noise_mrad > 0.0 ? std::optional(base.yaw.noise_mrad) : std::nullopt;
  const Eigen::Matrix2d rate_map = Eigen::Matrix2d::Zero();
  const Rocket& rocket = model.rocket();
  double rate_variance = 0.0;
  double largest = 0.0;
  for (int i = 0; i < kNumRocketFactors; ++i) {
    const double tol = rocket.tolerance[static_cast<std::size_t>(i)];
    if (!(tol > 0.0)) continue;
    FactorEffect e;
    e.factor = i;
    e.name = rocket_factor_names()[static_cast<std::size_t>(i)];
    e.tolerance = tol;
    Moved up{}, down{};
    try {
      up = refit(model, i, kStep, samples, fixed_weights, base, rate_map);
      down = refit(model, i, -kStep, samples, fixed_weights, base, rate_map);
    } catch (const std::runtime_error& err) {  // FitError, ModelError
      u.warnings.push_back(fmt::format("rocket tolerance of {} not propagated: {}", e.name, err.what()));
      continue;
    }
    e.d_value = (up.value - down.value) / (2.0 * kStep);
    e.d_rate_mrad_s = (up.rate - down.rate) / (2.0 * kStep);
    e.d_magnitude_mrad_s = (up.magnitude - down.magnitude) / (2.0 * kStep);
    e.rate_sigma_mrad_s = std::abs(e.d_magnitude_mrad_s) * tol;
    u.covariance += (tol * tol) * e.d_value * e.d_value.transpose();
    rate_variance += e.rate_sigma_mrad_s * e.rate_sigma_mrad_s;
    if (e.rate_sigma_mrad_s > largest) {
      largest = e.rate_sigma_mrad_s;
      u.dominant = e.name;
    }
    u.factors.push_back(std::move(e));
  }
  for (int j = 0; j < kNumParams; ++j) {
    u.sigma_rocket(j) = base.fixed[static_cast<std::size_t>(j)] ? 0.0 : std::sqrt(u.covariance(j, j));
    u.sigma_combined(j) = std::hypot(u.sigma_data(j), u.sigma_rocket(j));
  }
  u.rate_sigma_rocket_mrad_s = std::sqrt(rate_variance);
  u.rate_sigma_combined_mrad_s = std::hypot(u.rate_sigma_data_mrad_s, u.rate_sigma_rocket_mrad_s);
  return u;
}

}  // namespace lever
