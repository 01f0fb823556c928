// The output-error fit on the nonlinear two-body simulation (nonlinear_fit.hpp, docs/diagnose.md
// §M "Large motion"): its prediction against lever-sim's own nonlinear records (which apply the
// instrument's effects in sim/simulate.cpp, an independent code path), its estimates against
// the simulated truth, and diagnose's headline on large-motion records against the
// simulation's H_perp / I_T at EOG.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "lever/estimation/discrepancy.hpp"
#include "lever/estimation/headline.hpp"
#include "lever/estimation/nonlinear_fit.hpp"
#include "lever/model/effects.hpp"
#include "lever/sim/simulate.hpp"

using namespace lever;

namespace {

/// GEM 7 at half its spin (23.5 rad/s) with a launcher rate and a dynamic imbalance of
/// `imbalance_mrad`: the large-motion record.
SimRequest half_spin_gem7(double imbalance_mrad, double noise_mrad, std::uint64_t seed) {
  SimRequest req;
  req.rocket = rocket_preset("gem7");
  req.rocket.spin_rate_rad_s *= 0.5;
  req.rocket_ref = "gem7-half-spin";
  req.model = SimModel::kNonlinear;
  req.truth << 0.4e-3, -0.3e-3, 0.21, -0.12, 1.5e-3, -2.0e-3;
  req.dt_ms = 1.0;
  req.t_end_ms = 300.0;
  req.noise_mrad = noise_mrad;
  req.seed = seed;
  req.hidden.imbalance_rad = 1e-3 * imbalance_mrad;
  req.hidden.imbalance_phase_rad = 0.7;
  req.hidden.launcher_rate_mrad_s = Eigen::Vector2d(12.0, -7.0);
  return req;
}

Eigen::VectorXd truth_theta(const ExtendedModel& m, const SimRequest& req) {
  Eigen::VectorXd th = m.neutral_theta(req.truth);
  const auto set = [&](const char* name, double v) {
    if (m.index_of(name) >= 0) th(m.index_of(name)) = v;
  };
  const HiddenEffects& h = req.hidden;
  set("imbalance_y_mrad", 1e3 * h.imbalance_rad * std::cos(h.imbalance_phase_rad));
  set("imbalance_z_mrad", 1e3 * h.imbalance_rad * std::sin(h.imbalance_phase_rad));
  set("launcher_rate_y_mrad_s", h.launcher_rate_mrad_s.x());
  set("launcher_rate_z_mrad_s", h.launcher_rate_mrad_s.y());
  set("bias_pitch_mrad", h.sensor_bias_mrad.x());
  set("bias_yaw_mrad", h.sensor_bias_mrad.y());
  set("clock_scale", h.clock_scale);
  set("axis_skew_mrad", h.axis_skew_mrad);
  set("gain_difference", (h.channel_gain.x() - h.channel_gain.y()) / (h.channel_gain.x() + h.channel_gain.y()));
  return th;
}

}  // namespace

TEST_CASE("the nonlinear prediction is lever-sim's nonlinear record, the instrument's effects included",
          "[nonlinear_fit]") {
  SimRequest req = half_spin_gem7(40.0, 0.0, 1);
  req.hidden.sensor_bias_mrad = Eigen::Vector2d(0.3, -0.2);
  req.hidden.clock_scale = 0.004;
  req.hidden.axis_skew_mrad = 15.0;
  req.hidden.channel_gain = Eigen::Vector2d(1.03, 0.97);  // common gain 1: only g is a parameter
  const FitSamples s = select_samples(simulate_flight(req));
  const ExtendedModel m(req.rocket, {Effect::kSensorBias, Effect::kLauncherRate, Effect::kDynamicImbalance,
                                     Effect::kClockScale, Effect::kChannelGain, Effect::kAxisSkew});
  Eigen::VectorXd p, y;
  nonlinear_predict(m, truth_theta(m, req), s, p, y);
  double worst = 0.0, size = 0.0;
  for (std::size_t i = 0; i < s.pitch.value_mrad.size(); ++i) {
    worst = std::max(worst, std::abs(p(static_cast<Eigen::Index>(i)) - s.pitch.value_mrad[i]));
    size = std::max(size, std::abs(s.pitch.value_mrad[i]));
  }
  for (std::size_t i = 0; i < s.yaw.value_mrad.size(); ++i)
    worst = std::max(worst, std::abs(y(static_cast<Eigen::Index>(i)) - s.yaw.value_mrad[i]));
  INFO("largest difference " << worst << " mrad on a record reaching " << size << " mrad");
  CHECK(size > 10.0);      // the motion is large: the closed form is off here
  CHECK(worst < 1e-5);     // the simulation's tolerance (1e-8 relative), not a physics difference
}

TEST_CASE("the output-error fit recovers a noise-free large-motion record's parameters and momentum",
          "[nonlinear_fit]") {
  const SimRequest req = half_spin_gem7(40.0, 0.0, 1);
  const FitSamples s = select_samples(simulate_flight(req));
  const ExtendedModel m(req.rocket, {Effect::kLauncherRate, Effect::kDynamicImbalance});
  const Eigen::VectorXd truth = truth_theta(m, req);
  // Started where the closed form lands (its own fit of the record), not at the truth.
  const ExtendedFit closed = fit_extended(m, s, m.neutral_theta(Params::Zero()));
  const ExtendedFit f = fit_nonlinear(m, s, closed.theta);
  INFO("closed-form imbalance " << closed.value("imbalance_y_mrad") << ", " << closed.value("imbalance_z_mrad")
                                << "; nonlinear " << f.value("imbalance_y_mrad") << ", " << f.value("imbalance_z_mrad")
                                << "; truth " << truth(m.index_of("imbalance_y_mrad")) << ", "
                                << truth(m.index_of("imbalance_z_mrad")) << "; rms " << f.pitch_rms_mrad);
  CHECK(f.pitch_rms_mrad < 1e-4);
  CHECK(f.yaw_rms_mrad < 1e-4);
  for (int i = 0; i < m.num_params(); ++i) CHECK(f.theta(i) == Approx(truth(i)).margin(1e-3));
  const Eigen::Vector2d want = true_transverse_rate_mrad_s(req);
  const TransverseRate got = transverse_rate_of(m, f);
  INFO("momentum " << got.total.rate_mrad_s.transpose() << " against the simulation's " << want.transpose());
  CHECK((got.total.rate_mrad_s - want).norm() < 1e-2 * want.norm());
}

// The closed-form forward selection names joint_stiffness, clock_scale, eog_time_offset or
// spin_rate_drift on these records and the imbalance is significant in no round: the momentum
// carriers (docs/diagnose.md §M) bring it into the headline, scored against the simulation, and
// the momentum is the simulation's own (noise-free, the closed form's map was off by 5e-4 of
// the total, ~3,000 of the fit's sigmas).
TEST_CASE("large motion at half spin: diagnose's total within 3 sigma of H_perp / I_T, noise-free and noisy",
          "[nonlinear_fit][slow]") {
  for (const double imbalance : {30.0, 40.0, 50.0}) {
    for (const double noise : {0.0, 0.05}) {
      const SimRequest req = half_spin_gem7(imbalance, noise, 7);
      const LeverRecord record = simulate_flight(req);
      const double truth = true_transverse_rate_mrad_s(req).norm();
      const DiagnoseResult d = diagnose_flight(record, req.rocket);
      const Headline& h = d.headline;
      std::string models;
      for (const ModelHeadline& mh : h.models)
        models += fmt::format(" [{} w {:.3f}: {:.3f} +- {:.3f}]", fmt::join(mh.names, "+"), mh.weight,
                              mh.total.total.magnitude_mrad_s, mh.total.total.sigma_mrad_s);
      INFO(fmt::format("imbalance {} mrad, noise {}: truth {:.3f}, total {:.3f} +- {:.3f}, found {}, chi2 {:.3g}, "
                       "nonlinear fits {}, unresolved {}, models{}",
                       imbalance, noise, truth, h.total_rate_mrad_s, h.total_sigma_mrad_s,
                       fmt::join(d.effects_found, "+"), h.large_motion_chi2, h.large_motion_nonlinear_fits,
                       h.large_motion_unresolved, models));
      CHECK(std::abs(h.total_rate_mrad_s - truth) <= 3.0 * h.total_sigma_mrad_s);
      CHECK(h.large_motion_corrected);
    }
  }
}

// Exact look-alikes (docs/diagnose.md §L): in the closed form sensor_bias, launcher_rate and
// dynamic_imbalance span one space beside the base model on a slowly spinning GEM 8, so any two
// of them fit a record with the same RSS (to 1e-13 of the BIC). Every one of the three pairs is
// a candidate (a subset of the pool or a momentum set), each is scored the same way, and none is
// dropped by a correction step: all three stay in the credible set, with equal weights where the
// stage was not entered (within §L's equivalence where it was), each pair's total within 3 sigma
// of the headline, and the record not determined. Measured: after the stage the three weigh
// 0.171 / 0.167 / 0.162 beside the selection's sensor_bias + eog_time_offset (0.500), totals
// 56.7 / 25.0 / 42.7 mrad/s, headline 32.5 +- 11.0.
TEST_CASE("exact look-alikes keep their weight through every stage and the sigma covers their totals",
          "[nonlinear_fit][headline]") {
  SimRequest req;
  req.rocket = rocket_preset("gem8");
  req.rocket.spin_rate_rad_s *= 0.5;
  req.rocket_ref = "gem8-half-spin";
  req.model = SimModel::kNonlinear;
  req.truth << 0.2e-3, -0.1e-3, 0.06, 0.03, 1.0e-3, -0.5e-3;
  req.dt_ms = 2.0;
  req.t_end_ms = 250.0;
  req.noise_mrad = 0.03;
  req.seed = 11;
  req.hidden.sensor_bias_mrad = Eigen::Vector2d(0.15, -0.10);
  req.hidden.launcher_rate_mrad_s = Eigen::Vector2d(8.0, -4.0);
  const DiagnoseResult d = diagnose_flight(simulate_flight(req), req.rocket);
  const Headline& h = d.headline;
  const std::vector<std::vector<std::string>> pairs = {
      {"sensor_bias", "launcher_rate"}, {"sensor_bias", "dynamic_imbalance"}, {"launcher_rate", "dynamic_imbalance"}};
  std::string models;
  for (const ModelHeadline& m : h.models)
    models += fmt::format(" [{} bic {:.6f} w {:.6f}: {:.3f} +- {:.3f}]", fmt::join(m.names, "+"), m.bic, m.weight,
                          m.total.total.magnitude_mrad_s, m.total.total.sigma_mrad_s);
  INFO(fmt::format("found {}, total {:.3f} +- {:.3f}, large motion chi2 {:.3g} corrected {}, models{}",
                   fmt::join(d.effects_found, "+"), h.total_rate_mrad_s, h.total_sigma_mrad_s, h.large_motion_chi2,
                   h.large_motion_corrected, models));
  REQUIRE(d.effects_found.size() == 2);
  std::vector<const ModelHeadline*> found;
  for (const auto& pair : pairs)
    for (const ModelHeadline& m : h.models)
      if (m.names == pair || m.names == std::vector<std::string>{pair[1], pair[0]}) found.push_back(&m);
  REQUIRE(found.size() == 3);
  for (const ModelHeadline* m : found) {
    if (h.large_motion_corrected) {
      // Scored against the simulation they differ only by its nonlinear terms: never by more
      // than §L's equivalence (a weight ratio of e).
      CHECK(m->weight <= std::exp(0.5 * kEquivalentBic) * found.front()->weight);
      CHECK(m->weight >= std::exp(-0.5 * kEquivalentBic) * found.front()->weight);
    } else {
      CHECK(m->weight == Approx(found.front()->weight).epsilon(1e-6));
    }
    CHECK(std::abs(m->total.total.magnitude_mrad_s - h.total_rate_mrad_s) <= 3.0 * h.total_sigma_mrad_s);
  }
  // Their totals differ by tens of mrad/s: the record does not determine the rate, and says so.
  CHECK_FALSE(h.determined);
}
