// The goal decision (estimation/goal.hpp, stats' magnitude distribution; docs/goal.md), checked
// against independent sources: Boost's noncentral chi-squared for the isotropic case, a direct
// 2-D sum over a grid for an anisotropic one, and Gaussian draws for the error rates and the
// interval's coverage that the construction promises.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include <boost/math/distributions/non_central_chi_squared.hpp>
#include <Eigen/Dense>

#include "lever/errors.hpp"
#include "lever/estimation/goal.hpp"
#include "lever/estimation/stats.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/io/rocket_writer.hpp"
#include "lever/model/rocket_fingerprint.hpp"

using namespace lever;

namespace {

// P(|x| <= r) for x ~ N(m, s^2 I): |x|^2 / s^2 is noncentral chi-squared, 2 dof, lambda |m|^2 / s^2.
double rice_cdf(double r, double m, double s) {
  if (!(r > 0.0)) return 0.0;
  const double x = r * r / (s * s), lambda = m * m / (s * s);
  if (lambda == 0.0) return -std::expm1(-0.5 * x);
  return boost::math::cdf(boost::math::non_central_chi_squared(2.0, lambda), x);
}

// The same probability by a midpoint sum over a fine grid of the disk's bounding square.
double grid_disk(const Eigen::Vector2d& m, const Eigen::Matrix2d& C, double r, int n = 1500) {
  const Eigen::Matrix2d P = C.inverse();
  const double norm = 1.0 / (2.0 * std::numbers::pi * std::sqrt(C.determinant()));
  const double h = 2.0 * r / n;
  double sum = 0.0;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const Eigen::Vector2d x(-r + (i + 0.5) * h, -r + (j + 0.5) * h);
      if (x.squaredNorm() > r * r) continue;
      const Eigen::Vector2d d = x - m;
      sum += std::exp(-0.5 * d.dot(P * d));
    }
  }
  return sum * norm * h * h;
}

stats::PlanarEstimate estimate(const Eigen::Vector2d& v, const Eigen::Matrix2d& C) { return {v, C, 1.0}; }

}  // namespace

TEST_CASE("the disk probability of a planar Gaussian is the Rice CDF when isotropic and a 2-D sum otherwise",
          "[goal][stats]") {
  const Eigen::Matrix2d I = Eigen::Matrix2d::Identity();
  for (const double s : {0.5, 2.0, 3.3})
    for (const double m : {0.0, 1.0, 5.0, 10.0, 110.0})
      for (const double r : {0.1, 3.0, 9.0, 10.0, 12.0, 109.0}) {
        INFO("s " << s << " |m| " << m << " r " << r);
        const double want = rice_cdf(r, m, s);
        CHECK(stats::disk_probability(Eigen::Vector2d(m * 0.6, m * 0.8), s * s * I, r) == Approx(want).margin(2e-9));
      }
  // Anisotropic and correlated, the mean off both axes.
  Eigen::Matrix2d C;
  C << 4.0, 1.5, 1.5, 1.0;
  for (const double r : {1.0, 4.0, 7.0}) {
    const Eigen::Vector2d m(3.0, 1.0);
    INFO("r " << r);
    CHECK(stats::disk_probability(m, C, r) == Approx(grid_disk(m, C, r)).margin(2e-4));
  }
  CHECK(stats::disk_probability(Eigen::Vector2d(1, 1), I, 0.0) == 0.0);
}

TEST_CASE("the magnitude's CDF bounds are the extremes over the true vector's direction", "[goal][stats]") {
  Eigen::Matrix2d C;
  C << 9.0, -2.0, -2.0, 2.5;
  const double rho = 10.0;
  for (const double t : {6.0, 10.0, 13.0}) {
    double lo = 1.0, hi = 0.0;
    for (int k = 0; k < 720; ++k) {
      const double phi = 2.0 * std::numbers::pi * k / 720;
      const double p = stats::disk_probability(rho * Eigen::Vector2d(std::cos(phi), std::sin(phi)), C, t);
      lo = std::min(lo, p);
      hi = std::max(hi, p);
    }
    const stats::MagnitudeCdf b = stats::magnitude_cdf(t, rho, C);
    INFO("t " << t);
    // The extremes lie on the principal axes, which the scan's half-degree grid misses by a
    // little: the bounds are at or beyond the scan's and within its grid error.
    CHECK(b.low <= lo + 1e-9);
    CHECK(b.high >= hi - 1e-9);
    CHECK(lo - b.low < 1e-4);
    CHECK(b.high - hi < 1e-4);
    CHECK(b.low < b.high);
  }
  // Isotropic: one value, the Rice CDF.
  const stats::MagnitudeCdf iso = stats::magnitude_cdf(9.0, 10.0, 4.0 * Eigen::Matrix2d::Identity());
  CHECK(iso.low == iso.high);
  CHECK(iso.low == Approx(rice_cdf(9.0, 10.0, 2.0)).margin(1e-9));
}

TEST_CASE("the decision rule: meets below 1 - c, exceeds above c, undecided between", "[goal]") {
  CHECK(decide_goal(0.049, 0.95) == GoalDecision::kMeets);
  CHECK(decide_goal(0.0501, 0.95) == GoalDecision::kUndecided);
  CHECK(decide_goal(0.5, 0.95) == GoalDecision::kUndecided);
  CHECK(decide_goal(0.95, 0.95) == GoalDecision::kUndecided);
  CHECK(decide_goal(0.951, 0.95) == GoalDecision::kExceeds);
  CHECK(decide_goal(0.15, 0.8) == GoalDecision::kMeets);
  CHECK(to_string(GoalDecision::kMeets) == "meets");
  CHECK(to_string(GoalDecision::kExceeds) == "exceeds");
  CHECK(to_string(GoalDecision::kUndecided) == "undecided");
  CHECK(goal_spec_problem({10.0, 0.95}).empty());
  CHECK_FALSE(goal_spec_problem({0.0, 0.95}).empty());
  CHECK_FALSE(goal_spec_problem({10.0, 0.5}).empty());
  CHECK_FALSE(goal_spec_problem({10.0, 1.0}).empty());
  // The command line wins over the rocket file, which wins over the default.
  Rocket r;
  CHECK(goal_spec({}, r).goal_mrad_s == kMallaunchGoal_mrad_s);
  r.goal_mrad_s = 7.0;
  CHECK(goal_spec({}, r).goal_mrad_s == 7.0);
  CHECK(goal_spec({12.0, 0.9}, r).goal_mrad_s == 12.0);
  CHECK(goal_spec({12.0, 0.9}, r).confidence == 0.9);
}

TEST_CASE("isotropic p_exceeds is the Rice CDF at the goal, and a mixture averages its members'", "[goal]") {
  const Eigen::Matrix2d C = 2.8 * 2.8 * Eigen::Matrix2d::Identity();
  const stats::PlanarEstimate e = estimate(Eigen::Vector2d(8.0, 0.0), C);
  const double p = stats::exceedance_probability(std::span(&e, 1), 10.0);
  CHECK(p == Approx(rice_cdf(8.0, 10.0, 2.8)).margin(1e-9));
  // The flat-prior posterior would say P(|w| > 10) = 1 - rice_cdf(10, 8, 2.8), larger: the Rice bias.
  CHECK(p < 1.0 - rice_cdf(10.0, 8.0, 2.8));
  const std::vector<stats::PlanarEstimate> mix = {{Eigen::Vector2d(8.0, 0.0), C, 3.0},
                                                  {Eigen::Vector2d(0.0, 14.0), C, 1.0}};
  CHECK(stats::exceedance_probability(mix, 10.0) ==
        Approx(0.75 * rice_cdf(8.0, 10.0, 2.8) + 0.25 * rice_cdf(14.0, 10.0, 2.8)).margin(1e-9));
  // No estimate (a headline without a credible model): no probability, and no decision.
  const GoalAssessment none = assess_goal(std::span<const stats::PlanarEstimate>(), GoalSpec{});
  CHECK(std::isnan(none.p_exceeds));
  CHECK(none.decision == GoalDecision::kUndecided);
}

TEST_CASE("the magnitude interval inverts the Rice distribution, never empty and never below zero", "[goal]") {
  const double s = 2.0, level = 0.95, alpha = 1.0 - level;
  const Eigen::Matrix2d C = s * s * Eigen::Matrix2d::Identity();
  const auto beta = [&](double rho) { return 0.5 * alpha * -std::expm1(-rho * rho / (2.0 * s * s)); };
  for (const double t : {0.3, 2.0, 5.0, 12.0, 110.0}) {
    const stats::PlanarEstimate e = estimate(Eigen::Vector2d(0.0, t), C);
    const stats::MagnitudeInterval i = stats::magnitude_interval(std::span(&e, 1), level);
    INFO("t " << t << ": [" << i.low << ", " << i.high << "]");
    CHECK(i.low >= 0.0);
    CHECK(i.low <= t);
    CHECK(i.high >= t);
    // The limits where the Rice CDF at t meets the tails (Boost's, not the code's quadrature).
    CHECK(rice_cdf(t, i.high, s) == Approx(beta(i.high)).margin(1e-6));
    if (i.low > 0.0) {
      CHECK(rice_cdf(t, i.low, s) == Approx(level + beta(i.low)).margin(1e-6));
    } else {
      CHECK(rice_cdf(t, 0.0, s) <= level + 1e-9);
    }
  }
  // Far from zero: the central interval, about t -+ 1.96 s.
  const stats::PlanarEstimate far = estimate(Eigen::Vector2d(110.0, 0.0), C);
  const stats::MagnitudeInterval fi = stats::magnitude_interval(std::span(&far, 1), level);
  CHECK(fi.low == Approx(110.0 - 1.96 * s).margin(0.1));
  CHECK(fi.high == Approx(110.0 + 1.96 * s).margin(0.1));
}

TEST_CASE("by Gaussian draws: wrong decisions at most 1 - c at the goal and the interval covers at every rate",
          "[goal]") {
  // An anisotropic, correlated covariance with sigma ~ goal / 3 (the GEM 8 record's scale), the
  // truth on the goal in several directions: the least favourable truth of both error rates.
  Eigen::Matrix2d C;
  C << 3.6 * 3.6, 2.0, 2.0, 2.4 * 2.4;
  const Eigen::LLT<Eigen::Matrix2d> llt(C);
  const GoalSpec spec{10.0, 0.95};
  std::mt19937_64 rng(29);
  std::normal_distribution<double> g(0.0, 1.0);
  const auto draw = [&](const Eigen::Vector2d& w) {
    return stats::PlanarEstimate{w + llt.matrixL() * Eigen::Vector2d(g(rng), g(rng)), C, 1.0};
  };
  const int n = 1500;
  for (const double phi : {0.0, 0.7, 1.6}) {
    const Eigen::Vector2d w = 10.0 * Eigen::Vector2d(std::cos(phi), std::sin(phi));
    int exceeds = 0, meets = 0;
    for (int i = 0; i < n; ++i) {
      const stats::PlanarEstimate e = draw(w);
      const GoalDecision d = decide_goal(stats::exceedance_probability(std::span(&e, 1), spec.goal_mrad_s), spec.confidence);
      exceeds += d == GoalDecision::kExceeds;
      meets += d == GoalDecision::kMeets;
    }
    INFO("direction " << phi << ": exceeds " << exceeds << ", meets " << meets << " of " << n);
    // At most 5%, with 3 binomial sigmas (1.7%) of room: the exact-boundary truth is the worst case.
    CHECK(exceeds <= static_cast<int>(n * (0.05 + 3.0 * std::sqrt(0.05 * 0.95 / n))));
    CHECK(meets <= static_cast<int>(n * (0.05 + 3.0 * std::sqrt(0.05 * 0.95 / n))));
  }
  // The interval at rho = 0, 3 and 10: the nominal 95% within three binomial sigmas, never below.
  for (const double rho : {0.0, 3.0, 10.0}) {
    const int m = 800;
    int covered = 0;
    for (int i = 0; i < m; ++i) {
      const stats::PlanarEstimate e = draw(Eigen::Vector2d(rho, 0.0));
      const stats::MagnitudeInterval iv = stats::magnitude_interval(std::span(&e, 1), 0.95);
      covered += iv.low <= rho && rho <= iv.high;
    }
    INFO("rho " << rho << ": covered " << covered << " of " << m);
    CHECK(covered >= static_cast<int>(m * (0.95 - 3.0 * std::sqrt(0.05 * 0.95 / m))));
  }
}

TEST_CASE("the sigma a flight needs to decide the goal: decided with the asked probability there", "[goal]") {
  const GoalSpec spec{10.0, 0.95};
  for (const double rate : {0.0, 5.0, 15.0, 30.0}) {
    const double s = sigma_to_decide(rate, spec, 0.9);
    INFO("rate " << rate << ": sigma " << s);
    REQUIRE(s > 0.0);
    CHECK(decision_probability(rate, s, spec) == Approx(0.9).margin(1e-4));
    CHECK(decision_probability(rate, 0.8 * s, spec) > 0.9);
  }
  CHECK(sigma_to_decide(10.0, spec) == 0.0);
  // Farther from the goal, a larger sigma still decides.
  CHECK(sigma_to_decide(30.0, spec, 0.9) > sigma_to_decide(15.0, spec, 0.9));
}

TEST_CASE("the rocket file's goal table: read, written back, refused when misspelt", "[goal][rocket]") {
  const Rocket gem8 = rocket_preset("gem8");
  const std::string text = rocket_toml(gem8);
  CHECK(text.find("[goal]") == std::string::npos);  // none given, none written
  const Rocket with = parse_rocket_toml(text + "[goal]\nmallaunch_rate_mrad_s = 8\n", "r.toml");
  REQUIRE(with.goal_mrad_s);
  CHECK(*with.goal_mrad_s == 8.0);
  // Written back and read again: the same rocket, a different one from the goal-less file.
  Rocket again = parse_rocket_toml(rocket_toml(with), "r.toml");
  CHECK(again.goal_mrad_s == with.goal_mrad_s);
  CHECK(rocket_fingerprint(again) == rocket_fingerprint(with));
  CHECK(rocket_fingerprint(with) != rocket_fingerprint(gem8));
  CHECK(rocket_fingerprint(parse_rocket_toml(text, "r.toml")) == rocket_fingerprint(gem8));
  for (const char* bad : {"[goal]\nmallaunch_rate = 8\n", "[goal]\nmallaunch_rate_mrad_s = -1\n",
                          "[goal]\nmallaunch_rate_mrad_s = \"ten\"\n", "goal = 3\n"}) {
    INFO(bad);
    // A top-level key after the [flight] table would belong to it: put it first there.
    const std::string t = std::string(bad).rfind("goal =", 0) == 0 ? std::string(bad) + text : text + bad;
    CHECK_THROWS_AS(parse_rocket_toml(t, "r.toml"), InputError);
  }
}
