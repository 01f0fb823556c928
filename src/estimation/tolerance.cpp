// Rocket tolerances propagated into the estimates and the mallaunch rate (tolerance.hpp).
#include "lever/estimation/tolerance.hpp"

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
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

/// How far the tangent may miss the refits at 1 +- s (in |omega'|, as a share of the linearised
/// sigma_rocket) before the sigma is taken from a Monte Carlo over the rocket instead. Were the
/// response quadratic, a miss m would add 2 m^2 to the variance (a x + b x^2 with x ~ N(0, s^2)
/// has variance a^2 s^2 + 2 b^2 s^4, and m = |b| s^2): at m = 0.1 sigma the tangent is 1% low.
/// Beyond that the shape is not known to be quadratic (it saturates, docs/tolerances.md) and
/// only the draws say how wrong the tangent is.
constexpr double kLinearityTolerance = 0.1;

/// The deviation of |omega'| from its tangent at 1 +- s for factor i, or NaN when a refit fails.
double tangent_miss(const TwoBodyModel& model, const FactorEffect& e, double magnitude, const FitSamples& samples,
                    const FitOptions& fixed_weights, const FitResult& base, const Eigen::Matrix2d& rate_map) {
  try {
    const Moved up = refit(model, e.factor, e.tolerance, samples, fixed_weights, base, rate_map);
    const Moved down = refit(model, e.factor, -e.tolerance, samples, fixed_weights, base, rate_map);
    return std::max(std::abs(up.magnitude - magnitude - e.tolerance * e.d_magnitude_mrad_s),
                    std::abs(down.magnitude - magnitude + e.tolerance * e.d_magnitude_mrad_s));
  } catch (const Error&) {
    return std::numeric_limits<double>::quiet_NaN();
  }
}

/// Standard normal draws by Box-Muller from the standard's fully specified mt19937_64, so that
/// the same record gives the same sigma (the same bytes) on every machine and library.
class NormalDraws {
 public:
  explicit NormalDraws(std::uint64_t seed) : rng_(seed) {}
  double next() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    // u1 in (0, 1]: log(0) never happens.
    const double u1 = (static_cast<double>(rng_() >> 11) + 1.0) * 0x1.0p-53;
    const double u2 = static_cast<double>(rng_() >> 11) * 0x1.0p-53;
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * std::numbers::pi * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * std::numbers::pi * u2);
  }

 private:
  std::mt19937_64 rng_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

/// The Monte Carlo over the rocket (docs/tolerances.md, "Monte Carlo"): kRocketDraws rockets
/// drawn from the tolerances (independent Gaussians on the factors), each refitting the same
/// samples with the same weights; the spreads of |omega'| and of the estimates are the sigmas.
/// A drawn rocket the model refuses (a factor drawn through zero) is left out and counted.
void monte_carlo_rocket(const TwoBodyModel& model, const FitSamples& samples, const FitOptions& fixed_weights,
                        const FitResult& base, const Eigen::Matrix2d& rate_map, RocketUncertainty& u) {
  const Rocket& rocket = model.rocket();
  NormalDraws z(kRocketDrawSeed);
  double sum = 0.0, sum2 = 0.0;
  Params mean = Params::Zero();
  Matrix6 scatter = Matrix6::Zero();
  int used = 0, refused = 0;
  for (int d = 0; d < kRocketDraws; ++d) {
    Rocket drawn = rocket;
    for (const FactorEffect& e : u.factors) drawn = scale_rocket_factor(drawn, e.factor, 1.0 + e.tolerance * z.next());
    try {
      const TwoBodyModel moved(drawn);
      const FitResult f = fit(moved, samples, fixed_weights);
      const double rate = mallaunch(moved, f.value, base.covariance, rate_map).magnitude_mrad_s;
      // Welford's update: the spread is small against the values, where sum-of-squares loses digits.
      ++used;
      const double delta = rate - sum;
      sum += delta / used;
      sum2 += delta * (rate - sum);
      const Params dp = f.value - mean;
      mean += dp / used;
      scatter += dp * (f.value - mean).transpose();
    } catch (const Error&) {  // FitError, ModelError
      ++refused;
    }
  }
  u.draws = used;
  if (refused > 0)
    u.warnings.push_back(fmt::format("Monte Carlo over the rocket: {} of {} drawn rockets refused by the model or the fit",
                                     refused, kRocketDraws));
  if (used < 2) {
    u.warnings.push_back("Monte Carlo over the rocket: too few usable draws; sigma(rocket) left linearised");
    return;
  }
  u.method = RocketSigmaMethod::kMonteCarlo;
  u.rate_sigma_rocket_mrad_s = std::sqrt(sum2 / (used - 1));
  u.covariance = scatter / (used - 1);
}

}  // namespace

const char* rocket_sigma_method_name(RocketSigmaMethod method) {
  return method == RocketSigmaMethod::kMonteCarlo ? "monte_carlo" : "linearised";
}

std::string rocket_sigma_method_text(const RocketUncertainty& u) {
  if (u.method == RocketSigmaMethod::kMonteCarlo)
    return fmt::format("  sigma(rocket) from {} rockets drawn from the tolerances: the fit's response is not straight "
                       "over them (the tangent misses the refits at 1 +- s by {:.3g} mrad/s; first order {:.3g})",
                       u.draws, u.tangent_miss_mrad_s, u.rate_sigma_rocket_linearised_mrad_s);
  return fmt::format("  sigma(rocket) linearised (the tangent meets the refits at 1 +- s within {:.3g} mrad/s)",
                     u.tangent_miss_mrad_s);
}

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
    } catch (const Error& err) {  // FitError, ModelError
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
  u.rate_sigma_rocket_mrad_s = std::sqrt(rate_variance);
  u.rate_sigma_rocket_linearised_mrad_s = u.rate_sigma_rocket_mrad_s;
  // The tangent is the answer only where the response is straight over the tolerances: refit
  // at 1 +- s of each factor; a miss of more than 10% of the linearised sigma (or any miss where
  // the tangent is flat) sends the sigma to the Monte Carlo. A bending frequency error turns
  // into a phase error of the record's many bending cycles: at a few percent of stiffness the
  // response is far from straight (docs/tolerances.md).
  double miss2 = 0.0;
  bool refused = false;
  for (const FactorEffect& e : u.factors) {
    const double miss = tangent_miss(model, e, base_rate.magnitude_mrad_s, samples, fixed_weights, base, rate_map);
    refused = refused || !std::isfinite(miss);
    if (std::isfinite(miss)) miss2 += miss * miss;
  }
  u.tangent_miss_mrad_s = std::sqrt(miss2);
  if (refused || u.tangent_miss_mrad_s > kLinearityTolerance * u.rate_sigma_rocket_linearised_mrad_s)
    monte_carlo_rocket(model, samples, fixed_weights, base, rate_map, u);
  for (int j = 0; j < kNumParams; ++j) {
    u.sigma_rocket(j) = base.fixed[static_cast<std::size_t>(j)] ? 0.0 : std::sqrt(u.covariance(j, j));
    u.sigma_combined(j) = std::hypot(u.sigma_data(j), u.sigma_rocket(j));
  }
  u.rate_sigma_combined_mrad_s = std::hypot(u.rate_sigma_data_mrad_s, u.rate_sigma_rocket_mrad_s);
  return u;
}

}  // namespace lever
