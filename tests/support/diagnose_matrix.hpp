#pragma once
// The flights of the diagnose acceptance matrix (issue 4): one definition shared by the
// tests (tests/test_discrepancy.cpp) and the dump that compares two builds' results on
// exactly those flights (tests/bench/diagnose_matrix_dump.cpp, tools/compare-diagnose.py).
#include <cmath>
#include <cstdint>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "lever/estimation/discrepancy.hpp"
#include "lever/sim/simulate.hpp"
#include "paper_values.hpp"

namespace lever {
namespace {  // each including program gets its own copy (one test or tool per binary)


struct Flight {
  std::string rocket;
  std::vector<std::string> effects;                // the hidden effects' catalog names
  std::map<std::string, double> truth;             // fitted-parameter name -> true value
  HiddenEffects hidden;
  double noise_mrad = 0.05;
  double dt_ms = 2.0;
  bool jitter = false;  // irregular sampling
  std::uint64_t seed = 1;
};

FitSamples simulate(const Flight& f) {
  SimRequest req;
  req.rocket = rocket_preset(f.rocket);
  req.rocket_ref = f.rocket;
  req.truth = test::paper_gem8_lsq();  // the seed paper's GEM 8 estimates: every flight's EOG conditions
  req.t_end_ms = 250.0;
  req.dt_ms = f.dt_ms;
  req.model = SimModel::kNonlinear;
  req.noise_mrad = f.noise_mrad;
  req.seed = f.seed;
  req.hidden = f.hidden;
  LeverRecord rec = simulate_flight(req);
  if (f.jitter) {
    // Irregular sampling: keep a random ~70% of each channel's samples, independently.
    std::mt19937_64 rng(f.seed * 7919);
    std::bernoulli_distribution keep(0.7);
    for (Channel* ch : {&rec.pitch, &rec.yaw}) {
      Channel out;
      for (std::size_t i = 0; i < ch->time_ms.size(); ++i)
        if (keep(rng)) {
          out.time_ms.push_back(ch->time_ms[i]);
          out.value_mrad.push_back(ch->value_mrad[i]);
          out.line.push_back(0);
        }
      *ch = out;
    }
  }
  return select_samples(rec);
}

std::vector<Flight> effect_flights() {
  std::vector<Flight> v;
  auto add = [&](std::string rocket, std::string effect, std::map<std::string, double> truth, HiddenEffects h,
                 double dt, bool jitter, std::uint64_t seed, double noise_mrad = 0.05) {
    Flight f;
    f.noise_mrad = noise_mrad;
    f.rocket = std::move(rocket);
    f.effects = {std::move(effect)};
    f.truth = std::move(truth);
    f.hidden = h;
    f.dt_ms = dt;
    f.jitter = jitter;
    f.seed = seed;
    v.push_back(f);
  };
  HiddenEffects h;
  h = {};
  h.sensor_bias_mrad = {0.4, -0.3};
  add("gem8", "sensor_bias", {{"bias_pitch_mrad", 0.4}, {"bias_yaw_mrad", -0.3}}, h, 2.0, false, 11);
  h = {};
  h.sensor_bias_mrad = {0.0, 0.5};
  add("gem7", "sensor_bias", {{"bias_pitch_mrad", 0.0}, {"bias_yaw_mrad", 0.5}}, h, 1.5, true, 12);
  h = {};
  h.sensor_bias_mrad = {-0.6, 0.2};
  add("gem8", "sensor_bias", {{"bias_pitch_mrad", -0.6}, {"bias_yaw_mrad", 0.2}}, h, 2.5, true, 13);

  h = {};
  h.spin_accel_rad_s2 = 200.0;
  add("gem8", "spin_rate_drift", {{"spin_accel_rad_s2", 200.0}}, h, 2.0, false, 21, 0.02);
  h = {};
  h.spin_accel_rad_s2 = -220.0;
  add("gem8", "spin_rate_drift", {{"spin_accel_rad_s2", -220.0}}, h, 1.5, true, 22, 0.02);
  h = {};
  h.spin_accel_rad_s2 = 80.0;
  add("gem7", "spin_rate_drift", {{"spin_accel_rad_s2", 80.0}}, h, 2.0, true, 23);

  h = {};
  h.stiffness_factor = 1.08;
  add("gem8", "joint_stiffness", {{"stiffness_factor", 1.08}}, h, 2.0, false, 31);
  h = {};
  h.stiffness_factor = 0.92;
  add("gem7", "joint_stiffness", {{"stiffness_factor", 0.92}}, h, 1.5, true, 32);
  h = {};
  h.stiffness_factor = 1.15;
  add("gem8", "joint_stiffness", {{"stiffness_factor", 1.15}}, h, 2.5, true, 33);

  h = {};
  h.damping_factor = 10.0;
  add("gem8", "joint_damping", {{"damping_factor", 10.0}}, h, 2.0, false, 41);
  h = {};
  h.damping_factor = 20.0;
  add("gem7", "joint_damping", {{"damping_factor", 20.0}}, h, 1.5, true, 42);
  h = {};
  h.damping_factor = 12.0;
  add("gem8", "joint_damping", {{"damping_factor", 12.0}}, h, 2.0, true, 43);

  h = {};
  h.launcher_rate_mrad_s = {50.0, -25.0};
  add("gem8", "launcher_rate", {{"launcher_rate_y_mrad_s", 50.0}, {"launcher_rate_z_mrad_s", -25.0}}, h, 2.0,
      false, 51, 0.03);
  h = {};
  h.launcher_rate_mrad_s = {-40.0, 60.0};
  add("gem7", "launcher_rate", {{"launcher_rate_y_mrad_s", -40.0}, {"launcher_rate_z_mrad_s", 60.0}}, h, 1.5,
      true, 52, 0.03);
  h = {};
  h.launcher_rate_mrad_s = {75.0, 0.0};
  add("gem8", "launcher_rate", {{"launcher_rate_y_mrad_s", 75.0}, {"launcher_rate_z_mrad_s", 0.0}}, h, 2.5, true,
      53, 0.03);

  h = {};
  h.imbalance_rad = 5e-3;
  h.imbalance_phase_rad = 0.5;
  add("gem8", "dynamic_imbalance",
      {{"imbalance_y_mrad", 5.0 * std::cos(0.5)}, {"imbalance_z_mrad", 5.0 * std::sin(0.5)}}, h, 2.0, false, 61);
  h = {};
  h.imbalance_rad = 6e-3;
  h.imbalance_phase_rad = -2.0;
  add("gem8", "dynamic_imbalance",
      {{"imbalance_y_mrad", 6.0 * std::cos(-2.0)}, {"imbalance_z_mrad", 6.0 * std::sin(-2.0)}}, h, 1.5, true, 62);
  h = {};
  // GEM 7 spins at 47 rad/s: its imbalance moment (J2 - A2) Omega1^2 eps is 16 times weaker,
  // so the GEM 7 flights of this matrix test the other effects.
  h.imbalance_rad = 8e-3;
  h.imbalance_phase_rad = 2.5;
  add("gem8", "dynamic_imbalance",
      {{"imbalance_y_mrad", 8.0 * std::cos(2.5)}, {"imbalance_z_mrad", 8.0 * std::sin(2.5)}}, h, 2.0, true, 63);

  h = {};
  h.aero_k = 3e4;
  add("gem8", "aero_moment", {{"aero_k_N_m_per_rad_s2", 3e4}}, h, 2.0, false, 71);
  h = {};
  h.aero_k = -2.5e4;
  add("gem8", "aero_moment", {{"aero_k_N_m_per_rad_s2", -2.5e4}}, h, 1.5, true, 72);
  h = {};
  h.aero_k = 5e4;
  add("gem7", "aero_moment", {{"aero_k_N_m_per_rad_s2", 5e4}}, h, 2.0, true, 73, 0.04);

  h = {};
  h.eog_offset_ms = 2.5;
  add("gem8", "eog_time_offset", {{"eog_offset_ms", 2.5}}, h, 2.0, false, 81, 0.04);
  h = {};
  h.eog_offset_ms = -1.5;
  add("gem7", "eog_time_offset", {{"eog_offset_ms", -1.5}}, h, 1.5, true, 82);
  h = {};
  h.eog_offset_ms = 4.0;
  add("gem8", "eog_time_offset", {{"eog_offset_ms", 4.0}}, h, 2.5, true, 83);
  return v;
}


/// Two flights with two hidden effects each, and the effects a diagnosis must name (sorted).
std::vector<std::pair<Flight, std::vector<std::string>>> two_hidden_effect_flights() {
  Flight a;
  a.rocket = "gem8";
  a.seed = 201;
  a.hidden.sensor_bias_mrad = {0.3, 0.3};
  a.hidden.spin_accel_rad_s2 = 70.0;
  Flight b;
  b.rocket = "gem7";
  b.seed = 202;
  b.dt_ms = 1.5;
  b.hidden.launcher_rate_mrad_s = {25.0, -15.0};
  b.hidden.stiffness_factor = 1.1;
  return {{a, {"sensor_bias", "spin_rate_drift"}}, {b, {"joint_stiffness", "launcher_rate"}}};
}

}  // namespace
}  // namespace lever
