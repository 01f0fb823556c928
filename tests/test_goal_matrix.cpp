// The goal decision's error rates and the total rate interval's coverage, by nonlinear
// simulation at the shipped record's sampling and noise (docs/goal.md "Error rates"): GEM 7 and
// GEM 8, true total rates 0, 5, 8, 10, 12, 15 and 30 mrad/s, 100 records per rocket and rate.
// Release only ([slow]): about 1,400 nonlinear simulations and fits. The table it prints is the
// one in docs/goal.md.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include <boost/math/distributions/binomial.hpp>
#include <Eigen/Dense>

#include "lever/estimation/fit.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/nonlinear_sim.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/flight.hpp"
#include "lever/sim/simulate.hpp"

using namespace lever;

namespace {

const std::string kShipped = std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv";

struct Shipped {
  std::vector<double> pitch_ms, yaw_ms;
  double pitch_noise_mrad = 0.0, yaw_noise_mrad = 0.0;
};

// The shipped record's instants per channel and the noise its own fit estimates.
Shipped shipped() {
  const LeverRecord rec = read_lever_csv(kShipped);
  const Report r = fit_flight(rec, rocket_preset("gem8"), "gem8", FlightOptions{});
  return {rec.pitch.time_ms, rec.yaw.time_ms, r.least_squares->pitch.noise_mrad, r.least_squares->yaw.noise_mrad};
}

// The truth's EOG state for a total rate of `rate` in direction `u`: the momentum at EOG is
// linear in the nose rates for given angles, so two probes of true_transverse_rate_mrad_s
// give the map and one solve the rates.
Params truth_for(const Rocket& rocket, const Eigen::Vector2d& angles_mrad, const Eigen::Vector2d& alpha_mrad,
                 double rate, const Eigen::Vector2d& u) {
  SimRequest q;
  q.rocket = rocket;
  q.model = SimModel::kNonlinear;
  q.truth << angles_mrad.x() * 1e-3, angles_mrad.y() * 1e-3, 0, 0, alpha_mrad.x() * 1e-3, alpha_mrad.y() * 1e-3;
  const Eigen::Vector2d a = true_transverse_rate_mrad_s(q);
  Eigen::Matrix2d B;
  for (int k = 0; k < 2; ++k) {
    SimRequest p = q;
    p.truth(kThetaRateN0 + k) = 0.1;  // rad/s
    B.col(k) = (true_transverse_rate_mrad_s(p) - a) / 0.1;
  }
  const Eigen::Vector2d rates = B.lu().solve(rate * u - a);
  q.truth(kThetaRateN0) = rates.x();
  q.truth(kPsiRateN0) = rates.y();
  return q.truth;
}

struct Record {
  LeverRecord record;
  double truth = 0.0;
};

Record make_record(const Rocket& rocket, const Shipped& s, double rate, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  const auto dir = [&] {
    const double phi = 2.0 * std::numbers::pi * unit(rng);
    return Eigen::Vector2d(std::cos(phi), std::sin(phi));
  };
  const Eigen::Vector2d angles(2.0 * unit(rng) - 1.0, 2.0 * unit(rng) - 1.0);
  const Eigen::Vector2d alpha = 5.0 * unit(rng) * dir();
  const Params truth = truth_for(rocket, angles, alpha, rate, dir());
  SimRequest check;
  check.rocket = rocket;
  check.model = SimModel::kNonlinear;
  check.truth = truth;
  Record out;
  out.truth = true_transverse_rate_mrad_s(check).norm();
  LeverRecord& rec = out.record;
  rec.source = "goal-matrix";
  rec.flight = std::to_string(seed);
  rec.t_eog_ms = 0.0;
  for (auto [times, ch, sigma] : {std::tuple{&s.pitch_ms, &rec.pitch, s.pitch_noise_mrad},
                                  std::tuple{&s.yaw_ms, &rec.yaw, s.yaw_noise_mrad}}) {
    std::vector<double> t_s;
    for (double t : *times) t_s.push_back(t * 1e-3);
    const std::vector<NonlinearSample> nose = simulate_nonlinear(rocket, truth, t_s);
    for (std::size_t i = 0; i < t_s.size(); ++i) {
      const double angle = ch == &rec.pitch ? nose[i].pitch_rad : nose[i].yaw_rad;
      ch->time_ms.push_back((*times)[i]);
      ch->value_mrad.push_back(angle * 1e3 + sigma * g(rng));
      ch->line.push_back(0);
    }
  }
  return out;
}

// The largest count of n binomial(p) trials that a rate of at most p gives with probability 0.999.
int binomial_upper(int n, double p) {
  return static_cast<int>(boost::math::quantile(boost::math::binomial(n, p), 0.999));
}

}  // namespace

TEST_CASE("goal decision error rates and the rate interval's coverage at the shipped sampling and noise",
          "[goal][slow]") {
  const Shipped s = shipped();
  const GoalSpec spec;  // 10 mrad/s at 95%
  const std::vector<double> rates = {0.0, 5.0, 8.0, 10.0, 12.0, 15.0, 30.0};
  const int per_rocket = 100;
  std::printf("goal %g mrad/s, confidence %g; shipped GEM 8 sampling (%zu pitch + %zu yaw), noise %.4f / %.4f mrad\n",
              spec.goal_mrad_s, spec.confidence, s.pitch_ms.size(), s.yaw_ms.size(), s.pitch_noise_mrad,
              s.yaw_noise_mrad);
  std::printf("%-6s %6s %5s %6s %9s %6s %8s %8s %10s %10s\n", "rocket", "rate", "n", "meets", "undecided", "exceeds",
              "covered", "sigma", "mean |w|", "mean p");
  for (const char* name : {"gem7", "gem8"}) {
    const Rocket rocket = rocket_preset(name);
    for (std::size_t k = 0; k < rates.size(); ++k) {
      const double rate = rates[k];
      int meets = 0, exceeds = 0, undecided = 0, covered = 0;
      double sigma = 0.0, mag = 0.0, p = 0.0;
      for (int i = 0; i < per_rocket; ++i) {
        const std::uint64_t seed = 29000000ULL + (std::string(name) == "gem7" ? 0 : 1000000) + 10000 * k + i;
        const Record r = make_record(rocket, s, rate, seed);
        REQUIRE(r.truth == Approx(rate).margin(1e-6));
        const Report rep = fit_flight(r.record, rocket, name, FlightOptions{});
        const Mallaunch& m = rep.mallaunch();
        const GoalAssessment& g = m.goal;
        meets += g.decision == GoalDecision::kMeets;
        exceeds += g.decision == GoalDecision::kExceeds;
        undecided += g.decision == GoalDecision::kUndecided;
        covered += g.rate_low_mrad_s <= r.truth && r.truth <= g.rate_high_mrad_s;
        sigma += m.total.total.sigma_mrad_s / per_rocket;
        mag += m.total.total.magnitude_mrad_s / per_rocket;
        p += g.p_exceeds / per_rocket;
      }
      std::printf("%-6s %6.1f %5d %6d %9d %6d %8d %8.2f %10.2f %10.3f\n", name, rate, per_rocket, meets, undecided,
                  exceeds, covered, sigma, mag, p);
      std::fflush(stdout);
      INFO(name << " at " << rate << " mrad/s: meets " << meets << ", exceeds " << exceeds << ", covered " << covered);
      // Wrong decisions: exceeds when the truth is within the goal (at it included), meets when above.
      if (rate <= spec.goal_mrad_s) CHECK(exceeds <= binomial_upper(per_rocket, 1.0 - spec.confidence));
      if (rate > spec.goal_mrad_s) CHECK(meets <= binomial_upper(per_rocket, 1.0 - spec.confidence));
      // Coverage at the stated level within the binomial spread (0.1% two-sided), at every rate.
      const boost::math::binomial cov(per_rocket, spec.confidence);
      CHECK(covered >= static_cast<int>(boost::math::quantile(cov, 0.0005)));
      CHECK(covered <= static_cast<int>(boost::math::quantile(cov, 0.9995)));
    }
  }
}
