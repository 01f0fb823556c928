// Tests of the model extensions (module effects): each path against an independent one.
#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "lever/errors.hpp"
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
                                             "channel_gain",      "axis_skew",         "outliers",
                                             "channel_delay"};
  REQUIRE(effect_catalog().size() == expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    CHECK(effect_catalog()[i].name == expected[i]);
    CHECK(effect_from_name(expected[i]) == effect_catalog()[i].effect);
  }
  CHECK_FALSE(effect_from_name("gremlins").has_value());
}

TEST_CASE("every catalog entry is complete: kind, units, ranges, momentum, model and simulation", "[effects][catalog]") {
  REQUIRE(effect_count() == static_cast<int>(effect_catalog().size()));
  for (std::size_t i = 0; i < effect_catalog().size(); ++i) {
    const EffectInfo& e = effect_catalog()[i];
    INFO(e.name);
    CHECK(static_cast<std::size_t>(e.effect) == i);  // the enum value is the entry's place, nothing more
    CHECK(catalog_entry_problems(e).empty());
    for (const std::string& p : catalog_entry_problems(e)) UNSCOPED_INFO(p);
  }
}

TEST_CASE("the completeness check refuses an entry with a field missing", "[effects][catalog]") {
  auto mentions = [](const std::vector<std::string>& problems, const std::string& what) {
    return std::any_of(problems.begin(), problems.end(), [&](const std::string& p) { return p.find(what) != std::string::npos; });
  };
  const EffectInfo complete = effect_info(Effect::kChannelGain);
  REQUIRE(catalog_entry_problems(complete).empty());
  {
    EffectInfo e = complete;
    e.kind = EffectKind::kUnstated;  // the kind left to the enum's order, as before the catalog said it
    CHECK(mentions(catalog_entry_problems(e), "no kind"));
  }
  {
    EffectInfo e = complete;
    e.params[0].unit.clear();
    CHECK(mentions(catalog_entry_problems(e), "no unit"));
  }
  {
    EffectInfo e = complete;
    e.params[0].upper = -0.1;  // the neutral gain difference 0 outside [-0.3, -0.1]
    CHECK(mentions(catalog_entry_problems(e), "not strictly inside its range"));
  }
  {
    EffectInfo e = complete;
    e.momentum_source.clear();
    CHECK(mentions(catalog_entry_problems(e), "no momentum source"));
  }
  {
    EffectInfo e = effect_info(Effect::kLauncherRate);
    e.momentum = nullptr;  // says it carries momentum, gives no map
    CHECK(mentions(catalog_entry_problems(e), "a momentum map exactly when"));
  }
  {
    EffectInfo e = effect_info(Effect::kDynamicImbalance);
    e.nonlinear = nullptr;
    CHECK(mentions(catalog_entry_problems(e), "without its switch in the nonlinear simulation"));
  }
  {
    EffectInfo e = complete;
    e.read = nullptr;
    CHECK(mentions(catalog_entry_problems(e), "a reading without its map"));
  }
  {
    EffectInfo e = complete;
    e.sim_flag.clear();
    CHECK(mentions(catalog_entry_problems(e), "no lever-sim flag"));
  }
}

TEST_CASE("a misspelt parameter name is an error, never a neutral value", "[effects][catalog]") {
  const ExtendedModel model(rocket_preset("gem8"), {Effect::kChannelGain});
  CHECK(model.index_of("gain_difference") >= 0);
  CHECK(model.index_of("axis_skew_mrad") == -1);  // a catalog parameter whose effect is not in the model
  CHECK_THROWS_AS(model.index_of("gain_diference"), ModelError);
  CHECK_THROWS_AS(catalog_param("stifness_factor"), ModelError);
  CHECK(catalog_param("stiffness_factor").entry->effect == Effect::kJointStiffness);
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

TEST_CASE("channel_delay: the yaw channel is the closed form at its tag less the delay, pitch untouched", "[effects]") {
  // Independent formulation: the base closed form evaluated at each channel's own instants.
  const Rocket rocket = rocket_preset("gem8");
  const TwoBodyModel base(rocket);
  const ExtendedModel model(rocket, {Effect::kChannelDelay, Effect::kClockScale, Effect::kEogTimeOffset});
  const std::vector<double> t = grid(0.2, 0.0071, 0.006);
  const double delay_ms = 1.7, e = 0.004, offset_ms = 0.8;
  Eigen::VectorXd theta = model.neutral_theta(paper_gem8_lsq());
  theta(model.index_of("channel_delay_ms")) = delay_ms;
  theta(model.index_of("clock_scale")) = e;
  theta(model.index_of("eog_offset_ms")) = offset_ms;
  Eigen::VectorXd pitch, yaw;
  model.predict(theta, t, t, pitch, yaw);
  for (std::size_t i = 0; i < t.size(); ++i) {
    // The tag is late on the lever's own clock: the clock and the EOG act on the delayed time.
    const double tp = (1 + e) * t[i] + offset_ms * 1e-3, ty = (1 + e) * (t[i] - delay_ms * 1e-3) + offset_ms * 1e-3;
    CHECK(pitch(static_cast<Eigen::Index>(i)) == Approx(base.nose_angles(paper_gem8_lsq(), tp).pitch_rad * 1e3).margin(1e-10));
    CHECK(yaw(static_cast<Eigen::Index>(i)) == Approx(base.nose_angles(paper_gem8_lsq(), ty).yaw_rad * 1e3).margin(1e-10));
  }
}

namespace {
// Design matrices of a time-varying model by both integrators, at one set of nonlinear values.
struct BothDesigns {
  Eigen::MatrixXd fast_pitch, fast_yaw, ref_pitch, ref_yaw;
};
BothDesigns both_designs(const Rocket& rocket, const std::vector<Effect>& effects,
                         const std::vector<std::pair<std::string, double>>& values, const std::vector<double>& tp,
                         const std::vector<double>& ty) {
  ExtendedModel model(rocket, effects);
  REQUIRE(model.time_varying());
  Eigen::VectorXd theta = model.neutral_theta(paper_gem8_lsq());
  for (const auto& [name, value] : values) theta(model.index_of(name)) = value;
  const Eigen::VectorXd nl = theta.tail(model.num_nonlinear());
  BothDesigns d;
  REQUIRE(model.integrator() == TimeVaryingIntegrator::kTaylor);
  model.design(nl, tp, ty, d.fast_pitch, d.fast_yaw);
  model.set_integrator(TimeVaryingIntegrator::kRk4Reference);
  model.design(nl, tp, ty, d.ref_pitch, d.ref_yaw);
  return d;
}
}  // namespace

TEST_CASE("the Taylor path equals the RK4 reference on time-varying flights", "[effects][taylor]") {
  // The RK4 reference is accurate to ~1e-7 of the response (0.05 ms steps); the two must agree
  // to that, column by column, for spin drift and aero moment with every other effect on, on
  // irregular instants on both sides of EOG (a clock offset moves samples before it).
  const std::vector<Effect> all = {Effect::kSensorBias,  Effect::kSpinRateDrift,   Effect::kJointStiffness,
                                   Effect::kJointDamping, Effect::kLauncherRate,    Effect::kDynamicImbalance,
                                   Effect::kAeroMoment,   Effect::kEogTimeOffset};
  std::vector<double> tp, ty;
  for (int i = 0; i < 90; ++i) tp.push_back(0.0027 * i + 0.0004 * std::sin(3.0 * i));
  for (int i = 0; i < 70; ++i) ty.push_back(0.0035 * i + 0.0007 * std::cos(2.0 * i));
  struct Case {
    const char* rocket;
    std::vector<Effect> effects;
    std::vector<std::pair<std::string, double>> values;
  };
  const std::vector<Case> cases = {
      {"gem8", {Effect::kSpinRateDrift}, {{"spin_accel_rad_s2", 150.0}}},
      {"gem8", {Effect::kSpinRateDrift}, {{"spin_accel_rad_s2", -300.0}}},
      {"gem8", {Effect::kAeroMoment}, {{"aero_k_N_m_per_rad_s2", 4e4}}},
      {"gem8", all,
       {{"spin_accel_rad_s2", 220.0}, {"aero_k_N_m_per_rad_s2", -2.5e4}, {"stiffness_factor", 1.07},
        {"damping_factor", 8.0}, {"eog_offset_ms", -4.0}}},
      {"gem7", all,
       {{"spin_accel_rad_s2", -80.0}, {"aero_k_N_m_per_rad_s2", 5e4}, {"stiffness_factor", 0.93},
        {"damping_factor", 15.0}, {"eog_offset_ms", 3.0}}},
  };
  for (const Case& c : cases) {
    const BothDesigns d = both_designs(rocket_preset(c.rocket), c.effects, c.values, tp, ty);
    REQUIRE(d.fast_pitch.cols() == d.ref_pitch.cols());
    for (Eigen::Index j = 0; j < d.ref_pitch.cols(); ++j) {
      const double scale = std::max(d.ref_pitch.col(j).cwiseAbs().maxCoeff(), d.ref_yaw.col(j).cwiseAbs().maxCoeff());
      const double diff = std::max((d.fast_pitch.col(j) - d.ref_pitch.col(j)).cwiseAbs().maxCoeff(),
                                   (d.fast_yaw.col(j) - d.ref_yaw.col(j)).cwiseAbs().maxCoeff());
      INFO(c.rocket << " with " << c.effects.size() << " effect(s), column " << j << ": |taylor - rk4| = " << diff
                    << " of " << scale);
      CHECK(scale > 0.0);
      CHECK(diff < 1e-6 * scale);
    }
  }
}

TEST_CASE("the Taylor path is the closed form to rounding when nothing varies", "[effects][taylor]") {
  // With no spin torque and no aero moment the time-varying system is Eq. (1) at constant
  // spin, whose closed form is exact: the Taylor series must reproduce it far below the RK4
  // reference's 1e-7, the proof that its truncation rule leaves only rounding.
  const Rocket rocket = rocket_preset("gem8");
  const std::vector<Effect> common = {Effect::kLauncherRate, Effect::kDynamicImbalance, Effect::kEogTimeOffset};
  std::vector<Effect> varying = common;
  varying.push_back(Effect::kSpinRateDrift);
  const ExtendedModel closed(rocket, common), taylor(rocket, varying);
  std::vector<double> t;
  for (int i = 0; i < 120; ++i) t.push_back(0.0021 * i);
  Eigen::VectorXd nl_closed(1), nl_taylor(2);
  nl_closed << -2.5;        // eog_offset_ms: samples before EOG too
  nl_taylor << 0.0, -2.5;   // spin_accel_rad_s2, eog_offset_ms (catalog order)
  REQUIRE(taylor.params()[static_cast<std::size_t>(taylor.num_linear())].name == "spin_accel_rad_s2");
  Eigen::MatrixXd cp, cy, tp, ty;
  closed.design(nl_closed, t, t, cp, cy);
  taylor.design(nl_taylor, t, t, tp, ty);
  const double scale = std::max(cp.cwiseAbs().maxCoeff(), cy.cwiseAbs().maxCoeff());
  const double diff = std::max((cp - tp).cwiseAbs().maxCoeff(), (cy - ty).cwiseAbs().maxCoeff());
  INFO("|taylor - closed form| = " << diff << " of " << scale);
  CHECK(diff < 1e-9 * scale);
}

TEST_CASE("a kept Taylor series gives the design of a new one", "[effects][taylor]") {
  // The Taylor path keeps the series of its last few sets of dynamics (docs/diagnose.md §T,
  // "Reuse") and reads a design whose time map (clock offset, clock scale) or instrument
  // (gain, skew) changed off it, extending it when the instants reach further. Every design of
  // one model, asked in an order that hits, extends and evicts the kept series, must equal the
  // design of a new model at the same values to rounding.
  const Rocket rocket = rocket_preset("gem8");
  const std::vector<Effect> effects = {Effect::kSpinRateDrift, Effect::kLauncherRate, Effect::kEogTimeOffset,
                                       Effect::kClockScale, Effect::kChannelGain};
  std::vector<double> tp, ty;
  for (int i = 0; i < 60; ++i) tp.push_back(0.004 * i + 0.0005 * std::sin(1.7 * i));
  for (int i = 0; i < 50; ++i) ty.push_back(0.0047 * i);
  const ExtendedModel kept(rocket, effects);
  REQUIRE(kept.num_nonlinear() == 4);  // spin_accel, eog_offset_ms, clock_scale, gain_difference
  // spin acceleration, clock offset (ms), clock scale, gain difference
  const std::vector<std::array<double, 4>> values = {
      {150.0, 0.0, 0.0, 0.0},  {150.0, -6.0, 0.0, 0.0},  {150.0, 4.0, 0.03, 0.0},   {150.0, 4.0, -0.04, 0.02},
      {-90.0, 1.0, 0.0, 0.0},  {20.0, 0.0, 0.0, 0.0},    {35.0, 0.0, 0.01, 0.0},    {36.0, 0.0, 0.0, 0.0},
      {150.0, -9.5, 0.05, 0.0}, {-90.0, 9.0, -0.05, 0.01}, {150.0, 0.0, 0.0, 0.0}};
  for (const auto& v : values) {
    const Eigen::VectorXd nl = Eigen::Map<const Eigen::Vector4d>(v.data());
    Eigen::MatrixXd kp, ky, np, ny;
    kept.design(nl, tp, ty, kp, ky);
    const ExtendedModel fresh(rocket, effects);
    fresh.design(nl, tp, ty, np, ny);
    const double scale = std::max(np.cwiseAbs().maxCoeff(), ny.cwiseAbs().maxCoeff());
    const double diff = std::max((kp - np).cwiseAbs().maxCoeff(), (ky - ny).cwiseAbs().maxCoeff());
    INFO("a = " << v[0] << ", offset " << v[1] << " ms, scale " << v[2] << ", gain " << v[3] << ": |kept - new| = "
                << diff << " of " << scale);
    CHECK(scale > 0.0);
    CHECK(diff <= 1e-12 * scale);
  }
  // A copy starts without series and gives the same designs.
  const ExtendedModel copy = kept;
  Eigen::MatrixXd cp, cy, kp, ky;
  const Eigen::Vector4d nl(150.0, 2.0, 0.0, 0.0);
  copy.design(nl, tp, ty, cp, cy);
  kept.design(nl, tp, ty, kp, ky);
  CHECK((cp - kp).cwiseAbs().maxCoeff() <= 1e-12 * kp.cwiseAbs().maxCoeff());
  CHECK((cy - ky).cwiseAbs().maxCoeff() <= 1e-12 * ky.cwiseAbs().maxCoeff());
}
