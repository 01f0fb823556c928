// Detection limits and the Cramer-Rao covariance (estimation/detection.hpp, docs/plan.md).
// Expected values come from elsewhere: the normal distribution for a one-parameter test with
// known noise, direct Monte Carlo of the selection's F-test and BIC rule, a second
// formulation of an effect's signature (the base model with a changed rocket), the fit's own
// reported uncertainties, and (in the [slow] case) the real diagnose procedure on simulated
// records.
#include <catch2/catch.hpp>

#include <chrono>
#include <map>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/estimation/detection.hpp"
#include "lever/estimation/discrepancy.hpp"
#include "lever/estimation/residual_tests.hpp"
#include "lever/io/lever_csv.hpp"
#include "support/paper_values.hpp"

using namespace lever;

namespace {

FitSamples gem8_shipped_samples() {
  const LeverRecord rec = read_lever_csv(std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv");
  return select_samples(rec);
}

FitSamples uniform_samples(double dt_ms, double t_end_ms, bool pitch = true, bool yaw = true) {
  std::vector<double> t;
  for (int i = 0; i * dt_ms <= t_end_ms + 1e-9; ++i) t.push_back(i * dt_ms);
  const std::vector<double> zero(t.size(), 0.0);
  return make_samples(pitch ? t : std::vector<double>{}, pitch ? zero : std::vector<double>{},
                      yaw ? t : std::vector<double>{}, yaw ? zero : std::vector<double>{});
}

DetectionContext base_context() {
  const ExtendedModel base(rocket_preset("gem8"), {});
  return {{}, base.neutral_theta(test::paper_gem8_lsq())};
}

double normal_sf(double x) { return 0.5 * std::erfc(x / std::sqrt(2.0)); }

}  // namespace

TEST_CASE("one parameter, known noise: the noncentrality is the normal power equation's root", "[detection]") {
  // chi-square(1, lambda) is (Z + sqrt(lambda))^2: power = Q(z - sqrt(lambda)) + Q(z + sqrt(lambda)).
  DetectionCriterion c;
  c.noise_known = true;
  c.significance = 0.01;
  c.candidates = 8;
  const double lambda = required_noncentrality(1, 100, 7, c);
  double z_lo = 0.0, z_hi = 10.0;  // two-sided critical z for 0.01/8, by bisection on erfc
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (z_lo + z_hi);
    (2.0 * normal_sf(mid) > 0.01 / 8 ? z_lo : z_hi) = mid;
  }
  const double s = std::sqrt(lambda);
  CHECK(normal_sf(z_lo - s) + normal_sf(z_lo + s) == Approx(0.9).epsilon(1e-7));
  CHECK(detection_critical_value(1, 100, 7, c) == Approx(z_lo * z_lo).epsilon(1e-8));
}

TEST_CASE("the F-test's noncentrality tends to the known-noise one as the residual dof grow", "[detection]") {
  DetectionCriterion f, chi2;
  f.require_bic = false;
  chi2.noise_known = true;
  for (int q : {1, 2}) {
    const double l_f = required_noncentrality(q, 200000, 8, f);
    const double l_chi2 = required_noncentrality(q, 200000, 8, chi2);
    CHECK(l_f == Approx(l_chi2).epsilon(2e-3));
    // Few residual dof need a stronger signal (the noise is estimated as well).
    CHECK(required_noncentrality(q, 30, 8, f) > 1.2 * l_chi2);
  }
}

TEST_CASE("at the predicted sensor-bias limit the selection's F-test and BIC rule fire 90% of the time",
          "[detection]") {
  // sensor_bias is linear, so the linearization is exact: a direct Monte Carlo of the rule
  // (diagnose's f_test and bic on the least-squares RSS of both models) must give the power.
  const Rocket rocket = rocket_preset("gem8");
  const FitSamples samples = gem8_shipped_samples();
  const double noise = 0.1;
  DetectionCriterion c;  // diagnose's defaults: 0.01 over the catalog's candidates, lower BIC
  const std::vector<DetectionLimit> lim =
      detection_limits(rocket, samples, base_context(), noise, {Effect::kSensorBias}, c);
  REQUIRE(lim.size() == 1);
  REQUIRE(lim[0].finite());
  const ExtendedModel m0(rocket, {}), m1(rocket, {Effect::kSensorBias});
  const Eigen::VectorXd none;
  Eigen::MatrixXd g0p, g0y, g1p, g1y;
  m0.design(none, samples.pitch.t_s, samples.yaw.t_s, g0p, g0y);
  m1.design(none, samples.pitch.t_s, samples.yaw.t_s, g1p, g1y);
  Eigen::MatrixXd G0(samples.size(), 6), G1(samples.size(), 8);
  G0 << g0p, g0y;
  G1 << g1p, g1y;
  const int n = static_cast<int>(samples.size());
  const double level = 0.01 / selection_candidates();
  auto rate_at = [&](double size, int trials, std::uint64_t seed) {
    Eigen::VectorXd theta = Eigen::VectorXd::Zero(8);
    theta.head(6) = test::paper_gem8_lsq() * 1e3;
    theta.tail(2) = size * lim[0].worst_direction;
    const Eigen::VectorXd truth = G1 * theta;
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> gauss(0.0, noise);
    int hits = 0;
    for (int k = 0; k < trials; ++k) {
      Eigen::VectorXd d = truth;
      for (Eigen::Index i = 0; i < d.size(); ++i) d(i) += gauss(rng);
      const double rss0 = (G0 * G0.colPivHouseholderQr().solve(d) - d).squaredNorm();
      const double rss1 = (G1 * G1.colPivHouseholderQr().solve(d) - d).squaredNorm();
      const auto ft = residual_tests::f_test(rss0, rss1, 6, 8, n);
      hits += (ft.p_value < level && residual_tests::bic(rss1, 8, n) < residual_tests::bic(rss0, 6, n)) ? 1 : 0;
    }
    return hits / static_cast<double>(trials);
  };
  const int trials = 4000;  // binomial sd 0.5% at 90%
  CHECK(rate_at(lim[0].value, trials, 11) == Approx(0.9).margin(0.02));
  const double half_power = detection_power(lim[0].noncentrality / 4, 2, n, 8, c);
  CHECK(rate_at(0.5 * lim[0].value, trials, 12) == Approx(half_power).margin(0.025));
  CHECK(half_power < 0.4);
}

TEST_CASE("the stiffness signature equals the base model's response to a changed joint", "[detection]") {
  // Second formulation: d(nose)/d(factor) from TwoBodyModel with k scaled by 1 +- h.
  const Rocket rocket = rocket_preset("gem8");
  const FitSamples samples = uniform_samples(5.0, 250.0);
  const ExtendedModel model(rocket, {Effect::kJointStiffness});
  Eigen::VectorXd theta = model.neutral_theta(test::paper_gem8_lsq());
  const Eigen::MatrixXd J = extended_jacobian(model, samples, theta);
  const double h = 1e-5;
  Rocket up = rocket, down = rocket;
  up.stiffness_N_m_per_rad *= 1 + h;
  down.stiffness_N_m_per_rad *= 1 - h;
  const TwoBodyModel mu(up), md(down);
  double worst = 0.0, scale = 0.0;
  for (std::size_t i = 0; i < samples.pitch.size(); ++i) {
    const double t = samples.pitch.t_s[i];
    const double d_mrad = (mu.nose_angles(test::paper_gem8_lsq(), t).pitch_rad -
                           md.nose_angles(test::paper_gem8_lsq(), t).pitch_rad) / (2 * h) * 1e3;
    worst = std::max(worst, std::abs(d_mrad - J(static_cast<Eigen::Index>(i), 6)));
    scale = std::max(scale, std::abs(d_mrad));
  }
  CHECK(scale > 1.0);  // a 1% error moves the nose by more than 0.01 mrad somewhere
  CHECK(worst < 1e-4 * scale);
}

TEST_CASE("a channel that is not sampled leaves its bias undetectable, the other one visible", "[detection]") {
  const Rocket rocket = rocket_preset("gem8");
  const FitSamples pitch_only = uniform_samples(2.0, 250.0, true, false);
  const auto lim = detection_limits(rocket, pitch_only, base_context(), 0.1, {Effect::kSensorBias}, {});
  REQUIRE(lim.size() == 1);
  CHECK_FALSE(lim[0].finite());
  CHECK(std::isfinite(lim[0].best_direction_value));
  CHECK(std::abs(lim[0].worst_direction(1)) == Approx(1.0).margin(1e-6));  // the yaw bias
  CHECK_FALSE(lim[0].note.empty());
}

TEST_CASE("limits scale with the noise and shrink with denser sampling", "[detection]") {
  const Rocket rocket = rocket_preset("gem8");
  const std::vector<Effect> effects = {Effect::kJointStiffness, Effect::kLauncherRate, Effect::kEogTimeOffset};
  const FitSamples sparse = uniform_samples(5.0, 250.0), dense = uniform_samples(1.0, 250.0);
  const auto a = detection_limits(rocket, sparse, base_context(), 0.1, effects, {});
  const auto b = detection_limits(rocket, sparse, base_context(), 0.2, effects, {});
  const auto c = detection_limits(rocket, dense, base_context(), 0.1, effects, {});
  for (std::size_t i = 0; i < effects.size(); ++i) {
    CHECK(b[i].value == Approx(2 * a[i].value).epsilon(1e-9));  // lambda is fixed by the counts
    // Five times the samples: roughly sqrt(5) smaller (the critical value changes a little).
    CHECK(c[i].value / a[i].value == Approx(1 / std::sqrt(5.0)).epsilon(0.1));
  }
}

TEST_CASE("the Cramer-Rao covariance is the fit's covariance when the noise is given", "[detection][plan]") {
  const Rocket rocket = rocket_preset("gem8");
  const TwoBodyModel model(rocket);
  const FitSamples samples = gem8_shipped_samples();
  FitOptions opt;
  opt.pitch_noise_mrad = 0.1;
  opt.yaw_noise_mrad = 0.12;
  const FitResult r = fit(model, samples, opt);
  const Matrix6 crb = cramer_rao_covariance(model, samples, 0.1, 0.12);
  for (int j = 0; j < kNumParams; ++j) {
    CHECK(std::sqrt(crb(j, j)) == Approx(r.sigma_white(j)).epsilon(1e-6));
    for (int k = 0; k < kNumParams; ++k)
      CHECK(crb(j, k) == Approx(r.cov_white(j, k)).margin(1e-6 * std::sqrt(crb(j, j) * crb(k, k))));
  }
}

TEST_CASE("too few samples for six parameters is refused, naming the problem", "[detection][plan]") {
  const TwoBodyModel model(rocket_preset("gem8"));
  const FitSamples three = uniform_samples(50.0, 100.0, true, false);
  CHECK_THROWS_AS(cramer_rao_covariance(model, three, 0.1, 0.1), FitError);
}

namespace {

struct RateCheck {
  std::string parameter, unit;
  double limit = 0.0;
  double predicted_half = 0.0;  // power at half the limit (lambda / 4)
  int hits_at = 0, hits_half = 0;
  int n_at = 0, n_half = 0;
};

// Records from the closed-form extended model with the effect at `size` times its worst
// direction plus Gaussian noise, through the real diagnose procedure (one round, the whole
// catalog as candidates: the Bonferroni divisor of the limit).
int detections(const Rocket& rocket, const FitSamples& sampling, Effect effect, const DetectionLimit& lim, double size,
               double noise, int records, std::uint64_t seed, std::map<std::string, int>* named = nullptr) {
  const ExtendedModel model(rocket, {effect});
  Eigen::VectorXd theta = model.neutral_theta(test::paper_gem8_lsq());
  int k = 0;
  for (int i = 0; i < model.num_params(); ++i)
    if (model.params()[static_cast<std::size_t>(i)].effect == static_cast<int>(effect))
      theta(i) += size * lim.worst_direction(k++);
  Eigen::VectorXd pitch, yaw;
  model.predict(theta, sampling.pitch.t_s, sampling.yaw.t_s, pitch, yaw);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, noise);
  DiagnoseOptions opt;
  opt.max_effects = 1;
  int hits = 0;
  for (int r = 0; r < records; ++r) {
    std::vector<double> p(pitch.data(), pitch.data() + pitch.size()), y(yaw.data(), yaw.data() + yaw.size());
    for (double& v : p) v += gauss(rng);
    for (double& v : y) v += gauss(rng);
    const FitSamples s = make_samples(sampling.pitch.time_ms, p, sampling.yaw.time_ms, y);
    const DiagnoseResult d = diagnose(rocket, s, opt);
    // Named, or named as an equivalent explanation (a look-alike the record cannot tell apart,
    // e.g. clock_scale for joint_stiffness: docs/diagnose.md §L).
    const std::string name = effect_info(effect).name;
    bool hit = !d.effects_found.empty() && d.effects_found.front() == name;
    for (const auto& alt : d.alternatives) hit = hit || (!alt.empty() && alt.front() == name);
    hits += hit ? 1 : 0;
    if (named) ++(*named)[d.effects_found.empty() ? "nothing" : d.effects_found.front()];
  }
  return hits;
}

RateCheck check_rates(const Rocket& rocket, const FitSamples& sampling, Effect effect, double noise, int n_at,
                      int n_half, std::uint64_t seed, std::map<std::string, int>* named = nullptr) {
  const ExtendedModel base(rocket, {});
  const DetectionContext context{{}, base.neutral_theta(test::paper_gem8_lsq())};
  const auto lim = detection_limits(rocket, sampling, context, noise, {effect}, {});
  RateCheck c;
  c.limit = lim.at(0).value;
  c.parameter = lim[0].parameter;
  c.unit = lim[0].unit;
  const int q = static_cast<int>(effect_info(effect).params.size());
  c.predicted_half = detection_power(lim[0].noncentrality / 4, q, static_cast<int>(sampling.size()), kNumParams + q, {});
  c.n_at = n_at;
  c.n_half = n_half;
  c.hits_at = detections(rocket, sampling, effect, lim[0], c.limit, noise, n_at, seed, named);
  c.hits_half = detections(rocket, sampling, effect, lim[0], 0.5 * c.limit, noise, n_half, seed + 1);
  return c;
}

}  // namespace

TEST_CASE("diagnose detects effects at the predicted limit 80-97% of the time, at half of it far less",
          "[detection][slow]") {
  // 30 records at the limit: a true rate in 80-97% gives at least 20 detections (the 2.5%
  // quantile of Binomial(30, 0.8)); 15 at half the limit, where the predicted power is ~0.3.
  struct Case {
    const char* rocket;
    bool shipped;
    double noise;
    Effect effect;
  };
  const Case cases[] = {
      // GEM 8's shipped sampling: launcher_rate, spin_rate_drift and joint_damping fall short of
      // 80% there (a look-alike wins, or the signature is not linear up to the limit): see
      // docs/plan.md §2 and its table; they are not claimed.
      {"gem8", true, 0.1, Effect::kSensorBias},       {"gem8", true, 0.1, Effect::kJointStiffness},
      {"gem7", false, 0.05, Effect::kSensorBias},     {"gem7", false, 0.05, Effect::kJointStiffness},
      {"gem7", false, 0.05, Effect::kEogTimeOffset},
  };
  std::uint64_t seed = 100;
  for (const Case& c : cases) {
    const Rocket rocket = rocket_preset(c.rocket);
    const FitSamples sampling = c.shipped ? gem8_shipped_samples() : uniform_samples(5.0, 250.0);
    const RateCheck r = check_rates(rocket, sampling, c.effect, c.noise, 30, 15, seed += 10);
    INFO(fmt::format("{} {}: limit {:.4g}, detected {}/{} at the limit, {}/{} at half (predicted {:.2f})", c.rocket,
                     effect_info(c.effect).name, r.limit, r.hits_at, r.n_at, r.hits_half, r.n_half, r.predicted_half));
    CHECK(r.hits_at >= 20);
    CHECK(r.hits_half <= 9);  // 60% of 15: well below the 80% floor
    CHECK(r.hits_at / 30.0 - r.hits_half / 15.0 > 0.3);
  }
}

TEST_CASE("detection-limit table of GEM 8's shipped sampling (run by hand)", "[.detection-table]") {
  const Rocket rocket = rocket_preset("gem8");
  const FitSamples sampling = gem8_shipped_samples();
  std::uint64_t seed = 7000;
  for (const EffectInfo& e : effect_catalog()) {
    if (e.params.empty()) continue;
    const auto t0 = std::chrono::steady_clock::now();
    std::map<std::string, int> named;
    const RateCheck r = check_rates(rocket, sampling, e.effect, 0.1, 40, 40, seed += 10, &named);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::string first;
    for (const auto& [name, count] : named) first += fmt::format("{}{} {}", first.empty() ? "" : ", ", name, count);
    fmt::print("| {} | {} {:.4g} {} | {}/{} | {}/{} (predicted {:.2f}) | {} | {:.0f} s |\n", e.name, r.parameter,
               r.limit, r.unit, r.hits_at, r.n_at, r.hits_half, r.n_half, r.predicted_half, first, s);
    std::fflush(stdout);
  }
}
