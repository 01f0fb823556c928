// The mallaunch rate at EOG (docs/two-body-model.md §7a, docs/diagnose.md §M): every source of
// transverse angular momentum against the independent nonlinear simulation's own H_perp / I_T,
// and the model-averaged headline against hand-computed mixtures.
#include <catch2/catch.hpp>

#include <cmath>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "lever/estimation/headline.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/model/effects.hpp"
#include "lever/model/two_body.hpp"
#include "lever/sim/simulate.hpp"
#include "support/paper_values.hpp"

using namespace lever;

namespace {

SimRequest nonlinear_request(const std::string& rocket, const Params& truth_si) {
  SimRequest req;
  req.rocket = rocket_preset(rocket);
  req.rocket_ref = rocket;
  req.truth = truth_si;
  req.model = SimModel::kNonlinear;
  return req;
}

/// Display units (mrad, mrad/s) of SI parameters.
Params display(const Params& si) { return 1e3 * si; }

/// Random EOG states: nose angles up to 1 mrad, rates 50-500 mrad/s, misalignment up to 5 mrad.
std::vector<Params> random_states(std::uint64_t seed, int n) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0), rate(0.05, 0.5), phase(0.0, 2.0 * std::numbers::pi);
  std::vector<Params> out;
  for (int i = 0; i < n; ++i) {
    const double r = rate(rng), ph = phase(rng);
    Params p;
    p << 1e-3 * u(rng), 1e-3 * u(rng), r * std::cos(ph), r * std::sin(ph), 5e-3 * u(rng), 5e-3 * u(rng);
    out.push_back(p);
  }
  return out;
}

}  // namespace

TEST_CASE("the vibration-induced rate is the nonlinear simulation's H_perp / I_T at EOG, the modal C is 0.25% high",
          "[mallaunch]") {
  for (const char* name : {"gem8", "gem7"}) {
    const Rocket rocket = rocket_preset(name);
    const TwoBodyModel model(rocket);
    std::vector<Params> states = random_states(name[3] == '8' ? 81 : 71, 6);
    states.push_back(test::paper_gem8_lsq());
    for (const Params& p : states) {
      const Eigen::Vector2d truth = true_transverse_rate_mrad_s(nonlinear_request(name, p));
      const Eigen::Vector2d linear = eog_transverse_rate_map(rocket) * display(p);
      const Mallaunch m = mallaunch(model, display(p), Matrix6::Zero());
      INFO(name << ": truth (" << truth.x() << ", " << truth.y() << "), linear (" << linear.x() << ", " << linear.y()
                << ") mrad/s");
      // The linearisation drops products of small quantities: ~1e-6 of the rate here.
      CHECK((linear - truth).norm() < 1e-5 * truth.norm());
      CHECK(m.magnitude_mrad_s == Approx(linear.norm()).epsilon(1e-12));
      CHECK(m.total.total.magnitude_mrad_s == Approx(linear.norm()).epsilon(1e-12));
      // The precession share C (dTheta, dPsi) overstates the rate the rocket keeps.
      const double modal = model.precession_share() * std::hypot(display(p)(kThetaRateN0), display(p)(kPsiRateN0));
      const double vib_only = model.momentum_c_factor() * std::hypot(display(p)(kThetaRateN0), display(p)(kPsiRateN0));
      CHECK(modal / vib_only - 1.0 == Approx(0.0025).margin(0.0002));
    }
    // C_H is the closed form k1 (J2 + sigma r2 L) / I_T - k1 / k2 (docs/two-body-model.md §7).
    const DerivedQuantities q = derive(rocket);
    const double L = rocket.body1.l_m + rocket.body2.r_m;
    const double a = rocket.body2.transverse_inertia_kg_m2 + q.sigma_kg * rocket.body2.r_m * L;
    CHECK(model.momentum_c_factor() == Approx(q.k1 * a / q.I_T_kg_m2 - q.k1 / q.k2).epsilon(1e-12));
  }
}

TEST_CASE("a launcher rate and a dynamic imbalance add their own momentum, as the simulation has it", "[mallaunch]") {
  for (const char* name : {"gem8", "gem7"}) {
    const Rocket rocket = rocket_preset(name);
    const Params p = test::paper_gem8_lsq();
    SimRequest req = nonlinear_request(name, p);
    const Eigen::Vector2d base_truth = true_transverse_rate_mrad_s(req);
    req.hidden.launcher_rate_mrad_s = {30.0, -20.0};
    const Eigen::Vector2d launcher_truth = true_transverse_rate_mrad_s(req) - base_truth;
    req.hidden.launcher_rate_mrad_s.setZero();
    req.hidden.imbalance_rad = 4e-3;
    req.hidden.imbalance_phase_rad = 0.7;
    const Eigen::Vector2d imbalance_truth = true_transverse_rate_mrad_s(req) - base_truth;
    req.hidden.launcher_rate_mrad_s = {30.0, -20.0};
    const Eigen::Vector2d both_truth = true_transverse_rate_mrad_s(req);

    const ExtendedModel model(rocket, {Effect::kLauncherRate, Effect::kDynamicImbalance});
    Eigen::VectorXd theta = model.neutral_theta(p);
    theta(model.index_of("launcher_rate_y_mrad_s")) = 30.0;
    theta(model.index_of("launcher_rate_z_mrad_s")) = -20.0;
    theta(model.index_of("imbalance_y_mrad")) = 4.0 * std::cos(0.7);
    theta(model.index_of("imbalance_z_mrad")) = 4.0 * std::sin(0.7);
    const Eigen::MatrixXd M = model.transverse_rate_map();
    const Eigen::VectorXd lin = theta.head(model.num_linear());
    std::vector<std::string> source(static_cast<std::size_t>(model.num_linear()), "vibration");
    for (const char* k : {"launcher_rate_y_mrad_s", "launcher_rate_z_mrad_s"})
      source[static_cast<std::size_t>(model.index_of(k))] = "launcher_rate";
    for (const char* k : {"imbalance_y_mrad", "imbalance_z_mrad"})
      source[static_cast<std::size_t>(model.index_of(k))] = "dynamic_imbalance";
    const TransverseRate t =
        transverse_rate(M, lin, Eigen::MatrixXd::Zero(model.num_linear(), model.num_linear()), source);
    REQUIRE(t.sources.size() == 3);
    INFO(name << ": launcher truth (" << launcher_truth.transpose() << "), imbalance truth (" << imbalance_truth.transpose()
              << "), total truth (" << both_truth.transpose() << ")");
    // The launcher's rate is carried one for one (a rigid rotation of the whole rocket).
    CHECK((t.sources[1].rate.rate_mrad_s - launcher_truth).norm() < 1e-4 * launcher_truth.norm());
    // The imbalanced body's momentum (J2 - A2) Omega1 eps / I_T: 37 mrad/s for 4 mrad on GEM 8.
    CHECK((t.sources[2].rate.rate_mrad_s - imbalance_truth).norm() < 1e-4 * imbalance_truth.norm());
    if (name[3] == '8') CHECK(imbalance_truth.norm() == Approx(37.1).margin(0.3));
    CHECK((t.total.rate_mrad_s - both_truth).norm() < 1e-4 * both_truth.norm());
    CHECK((t.sources[0].rate.rate_mrad_s + t.sources[1].rate.rate_mrad_s + t.sources[2].rate.rate_mrad_s -
           t.total.rate_mrad_s).norm() < 1e-12 * t.total.magnitude_mrad_s);
  }
}

TEST_CASE("the other catalog effects carry no momentum across EOG", "[mallaunch]") {
  // A sensor bias and the nonlinear effects leave H at EOG as the state makes it.
  const Rocket rocket = rocket_preset("gem8");
  const ExtendedModel base(rocket, {});
  const ExtendedModel all(rocket, {Effect::kSensorBias, Effect::kJointStiffness, Effect::kSpinRateDrift,
                                   Effect::kEogTimeOffset, Effect::kClockScale, Effect::kChannelGain});
  const Eigen::MatrixXd Mb = base.transverse_rate_map(), Ma = all.transverse_rate_map();
  CHECK(Ma.leftCols(kNumParams).isApprox(Mb));
  CHECK(Ma.rightCols(Ma.cols() - kNumParams).isZero(0.0));
  // The truth agrees: a spin drift and a stiffer joint do not move H_perp at EOG.
  SimRequest req = nonlinear_request("gem8", test::paper_gem8_lsq());
  const Eigen::Vector2d plain = true_transverse_rate_mrad_s(req);
  req.hidden.spin_accel_rad_s2 = 200.0;
  req.hidden.stiffness_factor = 1.1;
  CHECK((true_transverse_rate_mrad_s(req) - plain).norm() < 1e-9 * plain.norm());
}

TEST_CASE("the headline averages the credible models by BIC weight and adds their spread to the sigma",
          "[mallaunch][headline]") {
  auto model = [](double bic, double total, double sigma, const char* name) {
    ModelHeadline m;
    m.bic = m.evidence_bic = bic;
    m.names = {name};
    m.total.total = rate_vector(Eigen::Vector2d(total, 0.0), Eigen::Matrix2d::Identity() * sigma * sigma);
    m.total.sources = {{"vibration", m.total.total}};
    m.vibration = m.total.total;
    return m;
  };
  // Two look-alikes 1.2 BIC apart, 5 sigma apart in their headlines, and one far outside the window.
  const Headline h = average_headline({model(101.2, 77.4, 0.6, "joint_stiffness"), model(100.0, 74.1, 0.55, "clock_scale"),
                                       model(100.0 + kCredibleBic + 0.1, 10.0, 0.1, "sensor_bias")},
                                      false);
  REQUIRE(h.models.size() == 2);
  CHECK(h.models[0].names[0] == "clock_scale");
  const double w0 = 1.0 / (1.0 + std::exp(-0.6)), w1 = 1.0 - w0;
  CHECK(h.models[0].weight == Approx(w0).epsilon(1e-12));
  const double mu = w0 * 74.1 + w1 * 77.4;
  const double var = w0 * (0.55 * 0.55 + (74.1 - mu) * (74.1 - mu)) + w1 * (0.6 * 0.6 + (77.4 - mu) * (77.4 - mu));
  CHECK(h.total_rate_mrad_s == Approx(mu).epsilon(1e-12));
  CHECK(h.total_sigma_mrad_s == Approx(std::sqrt(var)).epsilon(1e-12));
  CHECK(h.total_sigma_mrad_s > 1.5);  // the spread dominates the statistical 0.6
  CHECK_FALSE(h.determined);
  // Agreeing models are determined, and one model is its own headline.
  const Headline one = average_headline({model(50.0, 20.0, 1.0, "base")}, false);
  CHECK(one.determined);
  CHECK(one.total_rate_mrad_s == 20.0);
  CHECK(one.total_sigma_mrad_s == Approx(1.0).epsilon(1e-12));
  const Headline close = average_headline({model(50.0, 20.0, 1.0, "a"), model(50.5, 20.5, 1.0, "b")}, false);
  CHECK(close.determined);
}
