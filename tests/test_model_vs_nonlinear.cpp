// The linear closed form (two_body) against the independent nonlinear simulation
// (nonlinear_sim): agreement, the quadratic shrink of the linearization error, and the
// factor C as the vibration-averaged transverse rate of the simulated rocket.
#include <catch2/catch.hpp>

#include <cmath>
#include <complex>
#include <numbers>
#include <vector>

#include "lever/model/nonlinear_sim.hpp"
#include "lever/model/two_body.hpp"
#include "support/paper_values.hpp"

using namespace lever;
using lever::test::paper_gem8_lsq;
using Complex = std::complex<double>;

namespace {

std::vector<double> grid(double t_end_s, double dt_s) {
  std::vector<double> t;
  for (int i = 0; i * dt_s <= t_end_s + 1e-12; ++i) t.push_back(i * dt_s);
  return t;
}

double max_nose_difference(const Rocket& rocket, const Params& p, const std::vector<double>& t) {
  const TwoBodyModel linear(rocket);
  const auto samples = simulate_nonlinear(rocket, p, t);
  double max_diff = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const NoseAngles n = linear.nose_angles(p, t[i]);
    max_diff = std::max({max_diff, std::abs(n.pitch_rad - samples[i].pitch_rad),
                         std::abs(n.yaw_rad - samples[i].yaw_rad)});
  }
  return max_diff;
}

// Hann-weighted mean of the ground-frame transverse rate turned back by the precession
// (e^{-i lambda t}): the bending modes (about 92 Hz from the ground) average out to ~1e-5
// of their amplitude over 250 ms, the precession mode's constant-magnitude rate remains.
Complex vibration_averaged_rate(const std::vector<double>& t, const std::vector<Complex>& rate,
                                double lambda_rad_s) {
  Complex sum = 0.0;
  double weight = 0.0;
  const double T = t.back();
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double hann = 0.5 - 0.5 * std::cos(2.0 * std::numbers::pi * t[i] / T);
    sum += hann * rate[i] * std::exp(Complex(0.0, -lambda_rad_s * t[i]));
    weight += hann;
  }
  return sum / weight;
}

}  // namespace

TEST_CASE("linear closed form matches the nonlinear simulation for GEM 8", "[two_body][nonlinear]") {
  const Rocket rocket = rocket_preset("gem8");
  const std::vector<double> t = grid(0.25, 0.001);
  const double diff = max_nose_difference(rocket, paper_gem8_lsq(), t);
  INFO("max |linear - nonlinear| nose angle over 0..250 ms = " << diff * 1e3 << " mrad");
  CHECK(diff < 0.005e-3);
  // The misalignment's force at P matters: the paper's pure-couple reading is farther off.
  const TwoBodyModel couple(rocket, ThrustModel::kPureCouple);
  const auto samples = simulate_nonlinear(rocket, paper_gem8_lsq(), t);
  double couple_diff = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const NoseAngles n = couple.nose_angles(paper_gem8_lsq(), t[i]);
    couple_diff = std::max({couple_diff, std::abs(n.pitch_rad - samples[i].pitch_rad),
                            std::abs(n.yaw_rad - samples[i].yaw_rad)});
  }
  INFO("pure-couple reading differs by " << couple_diff * 1e3 << " mrad");
  CHECK(couple_diff > 5.0 * diff);
}

TEST_CASE("linear closed form matches the nonlinear simulation for GEM 7", "[two_body][nonlinear]") {
  // The paper's GEM 7 case (Fig. 5): vibration and misalignment together.
  Params p;
  p << -0.25e-3, 0.25e-3, 0.364, 0.0, 0.677e-3, 4.5e-3;
  const double diff = max_nose_difference(rocket_preset("gem7"), p, grid(0.25, 0.001));
  INFO("GEM 7 max difference " << diff * 1e3 << " mrad");
  CHECK(diff < 0.005e-3);
}

TEST_CASE("linearization error shrinks faster than the inputs", "[two_body][nonlinear]") {
  // The relative error of a linearization shrinks at least quadratically with the inputs.
  // Here the absolute error even shrinks as the cube: turning the whole problem by 180 deg
  // about the launch line negates every transverse quantity, so the nose angles are odd in
  // the inputs and the second-order terms vanish. A wrong first-order term would give a
  // ratio of 2 per halving, a generic second-order error 4; we expect 8.
  const Rocket rocket = rocket_preset("gem8");
  const std::vector<double> t = grid(0.25, 0.002);
  // Scale up first so that the nonlinear terms stand well above the integrator's error.
  const double d4 = max_nose_difference(rocket, 4.0 * paper_gem8_lsq(), t);
  const double d2 = max_nose_difference(rocket, 2.0 * paper_gem8_lsq(), t);
  const double d1 = max_nose_difference(rocket, paper_gem8_lsq(), t);
  INFO("differences at scale 4, 2, 1: " << d4 << ", " << d2 << ", " << d1 << " rad");
  CHECK(d4 / d2 == Approx(8.0).epsilon(0.15));
  CHECK(d2 / d1 == Approx(8.0).epsilon(0.15));
}

TEST_CASE("C is the vibration-averaged transverse rate after EOG per unit nose rate",
          "[two_body][nonlinear]") {
  for (const char* name : {"gem8", "gem7"}) {
    const Rocket rocket = rocket_preset(name);
    const TwoBodyModel linear(rocket);
    const DerivedQuantities q = derive(rocket);
    const double lambda = q.I_A_kg_m2 * rocket.spin_rate_rad_s / q.I_T_kg_m2;
    Params p = Params::Zero();
    p(kThetaRateN0) = 0.1;  // 100 mrad/s nose pitch rate, vibration only
    const std::vector<double> t = grid(0.25, 0.0002);

    const auto samples = simulate_nonlinear(rocket, p, t);
    std::vector<Complex> rate(t.size());
    for (std::size_t i = 0; i < t.size(); ++i) {
      // Rate of body 1's axis e1 (the spin about e1 itself moves nothing): with
      // Theta ~ -e_Z and Psi ~ e_Y, dTheta + i dPsi = -de_Z/dt + i de_Y/dt.
      const Eigen::Vector3d de = samples[i].omega1_rad_s.cross(samples[i].body1_axis);
      rate[i] = Complex(-de.z(), de.y());
    }
    const Complex averaged = vibration_averaged_rate(t, rate, lambda);

    // The same average over the closed form's body-1 rate must give C itself: this checks
    // that the averaging removes the vibration, independently of the nonlinear model.
    std::vector<Complex> linear_rate(t.size());
    for (std::size_t i = 0; i < t.size(); ++i) {
      const TwoBodyModel::State st = linear.state(p, t[i]);
      linear_rate[i] = std::exp(Complex(0.0, rocket.spin_rate_rad_s * t[i])) * Complex(st.x(0), st.x(1));
    }
    const Complex linear_averaged = vibration_averaged_rate(t, linear_rate, lambda);

    INFO(name << ": C = " << linear.precession_share() << ", linear average " << std::abs(linear_averaged) / 0.1
              << ", nonlinear average " << std::abs(averaged) / 0.1);
    CHECK(std::abs(linear_averaged) / 0.1 == Approx(linear.precession_share()).epsilon(0.002));
    CHECK(std::abs(averaged) / 0.1 == Approx(linear.precession_share()).epsilon(0.02));
    // And it is along the nose rate (pitch), not turned.
    CHECK(std::abs(std::arg(averaged)) < 0.02);
  }
}
