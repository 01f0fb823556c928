// Tests of the model extensions (module effects): each path against an independent one.
#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

#include "lever/model/effects.hpp"
#include "lever/model/nonlinear_sim.hpp"
#include "support/paper_values.hpp"

using namespace lever;
using lever::test::paper_gem8_lsq;

namespace {
std::vector<double> grid(double t_end_s, double dt_s, double t0 = 0.0) {
  std::vector<double> t;
  for (int i = 0; t0 + i * dt_s <= t_end_s + 1e-12; ++i) t.push_back(t0 + i * dt_s);
  return t;
}
double max_abs(const Eigen::VectorXd& v) { return v.cwiseAbs().maxCoeff(); }
}  // namespace

TEST_CASE("catalog names are the issue's", "[effects]") {
  const std::vector<std::string> expected = {"sensor_bias",       "spin_rate_drift",   "joint_stiffness",
                                             "joint_damping",     "launcher_rate",     "dynamic_imbalance",
                                             "aero_moment",       "eog_time_offset",   "clock_scale",
                                             "channel_gain",      "axis_skew",         "outliers"};
  REQUIRE(effect_catalog().size() == expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    CHECK(effect_catalog()[i].name == expected[i]);
    CHECK(effect_from_name(expected[i]) == effect_catalog()[i].effect);
  }
  CHECK_FALSE(effect_from_name("gremlins").has_value());
}

TEST_CASE("the extended model without effects is the closed form", "[effects]") {
  const Rocket rocket = rocket_preset("gem8");
  const ExtendedModel model(rocket, {});
  const TwoBodyModel base(rocket);
  const std::vector<double> tp = grid(0.2, 0.0071), ty = grid(0.19, 0.0093, 0.001);
  Eigen::VectorXd pitch, yaw;
  model.predict(model.neutral_theta(paper_gem8_lsq()), tp, ty, pitch, yaw);
  for (std::size_t i = 0; i < tp.size(); ++i)
    CHECK(pitch(static_cast<Eigen::Index>(i)) == Approx(base.nose_angles(paper_gem8_lsq(), tp[i]).pitch_rad * 1e3).margin(1e-10));
  for (std::size_t i = 0; i < ty.size(); ++i)
    CHECK(yaw(static_cast<Eigen::Index>(i)) == Approx(base.nose_angles(paper_gem8_lsq(), ty[i]).yaw_rad * 1e3).margin(1e-10));
}

TEST_CASE("the time-varying integrator equals the closed form when nothing varies", "[effects]") {
  // Spin drift and aero moment active but zero: the RK4 path must reproduce the closed form,
  // with the other effects switched on too so that their columns are checked on both paths.
  const Rocket rocket = rocket_preset("gem8");
  const std::vector<Effect> common = {Effect::kSensorBias, Effect::kLauncherRate, Effect::kDynamicImbalance,
                                      Effect::kJointStiffness, Effect::kEogTimeOffset};
  std::vector<Effect> varying = common;
  varying.push_back(Effect::kSpinRateDrift);
  varying.push_back(Effect::kAeroMoment);
  const ExtendedModel closed(rocket, common), rk4(rocket, varying);
  REQUIRE_FALSE(closed.time_varying());
  REQUIRE(rk4.time_varying());
  Eigen::VectorXd a = closed.neutral_theta(paper_gem8_lsq()), b = rk4.neutral_theta(paper_gem8_lsq());
  for (const auto& [name, value] : std::vector<std::pair<std::string, double>>{
           {"bias_pitch_mrad", 0.3}, {"bias_yaw_mrad", -0.2}, {"launcher_rate_y_mrad_s", 20.0},
           {"launcher_rate_z_mrad_s", -10.0}, {"imbalance_y_mrad", 1.0}, {"imbalance_z_mrad", 0.5},
           {"stiffness_factor", 1.1}, {"eog_offset_ms", -3.0}}) {
    a(closed.index_of(name)) = value;
    b(rk4.index_of(name)) = value;
  }
  const std::vector<double> t = grid(0.25, 0.0037);
  Eigen::VectorXd pa, ya, pb, yb;
  closed.predict(a, t, t, pa, ya);
  rk4.predict(b, t, t, pb, yb);
  const double scale = std::max(max_abs(pa), max_abs(ya));
  INFO("max |rk4 - closed| = " << std::max(max_abs(pa - pb), max_abs(ya - yb)) << " mrad of " << scale);
  CHECK(max_abs(pa - pb) < 1e-6 * scale);
  CHECK(max_abs(ya - yb) < 1e-6 * scale);
}

TEST_CASE("spin-rate drift matches the nonlinear simulation with a spin torque", "[effects][nonlinear]") {
  const Rocket rocket = rocket_preset("gem8");
  const double spin_accel = 40.0;  // rad/s^2: +10 rad/s over 250 ms
  const DerivedQuantities q = derive(rocket);
  NonlinearOptions options;
  options.spin_torque_N_m = q.I_A_kg_m2 * spin_accel;  // Eq. (2): I_A dOmega1/dt = T_A
  const std::vector<double> t = grid(0.25, 0.002);
  const auto truth = simulate_nonlinear(rocket, paper_gem8_lsq(), t, options);

  const ExtendedModel drift(rocket, {Effect::kSpinRateDrift}), base(rocket, {});
  Eigen::VectorXd theta = drift.neutral_theta(paper_gem8_lsq());
  theta(drift.index_of("spin_accel_rad_s2")) = spin_accel;
  Eigen::VectorXd pd, yd, pb, yb;
  drift.predict(theta, t, t, pd, yd);
  base.predict(base.neutral_theta(paper_gem8_lsq()), t, t, pb, yb);
  double err_drift = 0.0, err_base = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const auto k = static_cast<Eigen::Index>(i);
    err_drift = std::max({err_drift, std::abs(pd(k) - truth[i].pitch_rad * 1e3), std::abs(yd(k) - truth[i].yaw_rad * 1e3)});
    err_base = std::max({err_base, std::abs(pb(k) - truth[i].pitch_rad * 1e3), std::abs(yb(k) - truth[i].yaw_rad * 1e3)});
  }
  INFO("spin drift model error " << err_drift << " mrad; constant-spin model error " << err_base << " mrad");
  CHECK(err_drift < 0.005);
  CHECK(err_base > 20.0 * err_drift);
}

TEST_CASE("instrument effects: the lever's clock, gains and axes act on the closed form as stated", "[effects]") {
  // Independent formulation: the base closed form evaluated at the true instants and mixed by
  // the lever's axes and gains by hand (docs/diagnose.md §9-§11).
  const Rocket rocket = rocket_preset("gem8");
  const TwoBodyModel base(rocket);
  const ExtendedModel model(rocket, {Effect::kClockScale, Effect::kChannelGain, Effect::kAxisSkew});
  REQUIRE_FALSE(model.time_varying());
  const std::vector<double> tp = grid(0.2, 0.0071), ty = grid(0.19, 0.0093, 0.001);
  const double e = 0.013, g = -0.04, skew = 0.07;  // skew in rad
  Eigen::VectorXd theta = model.neutral_theta(paper_gem8_lsq());
  theta(model.index_of("clock_scale")) = e;
  theta(model.index_of("gain_difference")) = g;
  theta(model.index_of("axis_skew_mrad")) = skew * 1e3;
  Eigen::VectorXd pitch, yaw;
  model.predict(theta, tp, ty, pitch, yaw);
  const double c = std::cos(skew / 2), s = std::sin(skew / 2);
  for (std::size_t i = 0; i < tp.size(); ++i) {
    const NoseAngles n = base.nose_angles(paper_gem8_lsq(), (1 + e) * tp[i]);
    CHECK(pitch(static_cast<Eigen::Index>(i)) == Approx((1 + g) * (c * n.pitch_rad + s * n.yaw_rad) * 1e3).margin(1e-10));
  }
  for (std::size_t i = 0; i < ty.size(); ++i) {
    const NoseAngles n = base.nose_angles(paper_gem8_lsq(), (1 + e) * ty[i]);
    CHECK(yaw(static_cast<Eigen::Index>(i)) == Approx((1 - g) * (s * n.pitch_rad + c * n.yaw_rad) * 1e3).margin(1e-10));
  }
}
