// The closed form's error at large motion and the defect-corrected fit (linearisation.hpp,
// docs/diagnose.md §M "Large motion"), against the nonlinear two-body simulation.
#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

#include "lever/estimation/discrepancy.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/estimation/headline.hpp"
#include "lever/estimation/linearisation.hpp"
#include "lever/model/effects.hpp"
#include "lever/sim/simulate.hpp"

using namespace lever;

namespace {

double rms(const LinearisationDefect& d) {
  double sum = 0.0;
  for (double x : d.pitch_mrad) sum += x * x;
  for (double x : d.yaw_mrad) sum += x * x;
  return std::sqrt(sum / static_cast<double>(d.pitch_mrad.size() + d.yaw_mrad.size()));
}

/// GEM 7 (slow spin: the imbalance's motion is largest) released with the given rates (and a
/// misalignment in proportion) and a tilted forward body, noise-free, nonlinear.
SimRequest imbalanced(double rate_mrad_s, double imbalance_mrad) {
  SimRequest req;
  req.rocket = rocket_preset("gem7");
  req.rocket_ref = "gem7";
  req.model = SimModel::kNonlinear;
  req.truth << 0.0, 0.0, 1e-3 * rate_mrad_s, -0.6e-3 * rate_mrad_s, 5e-6 * rate_mrad_s, -2.5e-6 * rate_mrad_s;
  req.hidden.imbalance_rad = 1e-3 * imbalance_mrad;
  req.hidden.imbalance_phase_rad = 0.7;
  return req;
}

/// theta of the imbalance model at a request's truth (fit units).
Eigen::VectorXd truth_theta(const ExtendedModel& m, const SimRequest& req) {
  Eigen::VectorXd th = m.neutral_theta(req.truth);
  th(m.index_of("imbalance_y_mrad")) = 1e3 * req.hidden.imbalance_rad * std::cos(req.hidden.imbalance_phase_rad);
  th(m.index_of("imbalance_z_mrad")) = 1e3 * req.hidden.imbalance_rad * std::sin(req.hidden.imbalance_phase_rad);
  return th;
}

}  // namespace

TEST_CASE("the closed form's defect vanishes faster than the motion: second order or higher", "[linearisation]") {
  const ExtendedModel m(rocket_preset("gem7"), {Effect::kDynamicImbalance});
  const SimRequest small = imbalanced(20.0, 2.0), large = imbalanced(200.0, 20.0);
  const FitSamples s = select_samples(simulate_flight(small));
  const double d_small = rms(linearisation_defect(m, truth_theta(m, small), s));
  const double d_large = rms(linearisation_defect(m, truth_theta(m, large), s));
  INFO("defect RMS " << d_small << " mrad at 1x, " << d_large << " at 10x");
  // Linear terms agree by construction: a unit slip (mrad for rad, say) would leave a defect
  // growing as the motion, 10x; the neglected products grow as its square or faster.
  CHECK(d_large > 80.0 * d_small);
  CHECK(d_small < 1e-4);
}

TEST_CASE("the instrument's parameters do not change the defect: they act on both models alike", "[linearisation]") {
  const ExtendedModel m(rocket_preset("gem7"), {Effect::kSensorBias, Effect::kDynamicImbalance, Effect::kChannelGain});
  const SimRequest req = imbalanced(200.0, 20.0);
  const FitSamples s = select_samples(simulate_flight(req));
  Eigen::VectorXd th = truth_theta(m, req);
  const LinearisationDefect plain = linearisation_defect(m, th, s);
  th(m.index_of("bias_pitch_mrad")) = 0.3;
  th(m.index_of("gain_difference")) = 0.02;
  const LinearisationDefect instrumented = linearisation_defect(m, th, s);
  REQUIRE(plain.pitch_mrad.size() == instrumented.pitch_mrad.size());
  for (std::size_t i = 0; i < plain.pitch_mrad.size(); ++i) CHECK(instrumented.pitch_mrad[i] == plain.pitch_mrad[i]);
  CHECK(plain.chi2(0.01) > 1.0);  // and this motion is large enough to matter at 0.01 mrad
}

TEST_CASE("the defect-corrected fit recovers a large-motion record's state and momentum", "[linearisation]") {
  // 30 mrad of imbalance with 300 mrad/s of nose rate: the closed form alone is off by ~0.02 mrad.
  const SimRequest req = imbalanced(300.0, 30.0);
  const FitSamples s = select_samples(simulate_flight(req));
  const ExtendedModel m(rocket_preset("gem7"), {Effect::kDynamicImbalance});
  const ExtendedFit plain = fit_extended(m, s, m.neutral_theta(Params::Zero()));
  const ExtendedFit corrected = defect_corrected_fit(m, plain, s);
  const Eigen::Vector2d truth = true_transverse_rate_mrad_s(req);
  const double plain_error = (transverse_rate_of(m, plain).total.rate_mrad_s - truth).norm();
  const double corrected_error = (transverse_rate_of(m, corrected).total.rate_mrad_s - truth).norm();
  INFO("rate error " << plain_error << " -> " << corrected_error << " mrad/s of " << truth.norm()
                     << "; residual RMS " << std::sqrt(plain.rss / plain.n) << " -> " << std::sqrt(corrected.rss / corrected.n));
  CHECK(corrected_error < 0.2 * plain_error);
  CHECK(corrected.rss < 0.01 * plain.rss);
  const Eigen::Vector2d eps_true = 1e3 * req.hidden.imbalance_rad *
                                   Eigen::Vector2d(std::cos(req.hidden.imbalance_phase_rad), std::sin(req.hidden.imbalance_phase_rad));
  const Eigen::Vector2d eps(corrected.value("imbalance_y_mrad"), corrected.value("imbalance_z_mrad"));
  CHECK((eps - eps_true).norm() < 0.01 * eps_true.norm());
}
