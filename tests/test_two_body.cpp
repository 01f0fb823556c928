// Tests of the linearized two-body model (module two_body). Each physical claim is checked
// against something independent of the closed form: a direct numerical integration of
// Eq. (1) and (4), an independent Lagrangian of the non-spinning hinge, the rigid-body
// precession frequency, and conservation of angular momentum.
#include <catch2/catch.hpp>

#include <cmath>
#include <complex>
#include <memory>
#include <numbers>
#include <random>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include "lever/model/detail/odeint.hpp"

#include "lever/errors.hpp"
#include "lever/model/two_body.hpp"
#include "support/paper_values.hpp"

using namespace lever;
using lever::test::paper_gem8_lsq;
using Complex = std::complex<double>;

namespace {

Params random_params(std::mt19937& rng) {
  std::uniform_real_distribution<double> angle(-2e-3, 2e-3), rate(-0.5, 0.5), alpha(-5e-3, 5e-3);
  Params p;
  p << angle(rng), angle(rng), rate(rng), rate(rng), alpha(rng), alpha(rng);
  return p;
}

// Eq. (1) and (4) integrated numerically: state (x, Theta, Psi), Phi = Omega1 t.
struct DirectIntegration {
  Matrix6 A;
  Vector6 forcing;
  double spin;
  void operator()(const std::array<double, 8>& y, std::array<double, 8>& dy, double t) const {
    Vector6 x;
    for (int i = 0; i < 6; ++i) x(i) = y[i];
    const Vector6 dx = A * x + forcing;
    for (int i = 0; i < 6; ++i) dy[i] = dx(i);
    const double phi = spin * t;
    dy[6] = x(0) * std::cos(phi) - x(1) * std::sin(phi);  // Eq. (4a)
    dy[7] = x(0) * std::sin(phi) + x(1) * std::cos(phi);  // Eq. (4b)
  }
};

NoseAngles nose_from(const std::array<double, 8>& y, double spin, double t) {
  const double phi = spin * t;  // Eq. (5)
  return {y[6] + y[4] * std::cos(phi) - y[5] * std::sin(phi),
          y[7] + y[4] * std::sin(phi) + y[5] * std::cos(phi)};
}

// Nose rates from the state by differentiating Eq. (5) with Eq. (4) and dtheta/dt = omega.
Complex nose_rate(const TwoBodyModel::State& st, double spin, double t) {
  const Complex w(st.x(0), st.x(1)), u(st.x(2), st.x(3)), h(st.x(4), st.x(5));
  return std::exp(Complex(0, spin * t)) * (w + u + Complex(0, spin) * h);
}

}  // namespace

TEST_CASE("closed form equals direct numerical integration of Eq. (1)", "[two_body]") {
  namespace odeint = boost::numeric::odeint;
  std::mt19937 rng(20261213);
  for (const char* name : {"gem7", "gem8"}) {
    const Rocket rocket = rocket_preset(name);
    const TwoBodyModel model(rocket);
    const LinearMatrices& mats = model.matrices();
    for (int trial = 0; trial < 4; ++trial) {
      const Params p = trial == 0 ? paper_gem8_lsq() : random_params(rng);
      const EogState e = eog_state(rocket, p);
      DirectIntegration rhs{mats.I.lu().solve(mats.B),
                            mats.I.lu().solve(mats.T_alpha * p.tail<2>()), rocket.spin_rate_rad_s};
      std::array<double, 8> y{};
      for (int i = 0; i < 6; ++i) y[i] = e.x0(i);
      y[6] = e.Theta0_rad;
      y[7] = e.Psi0_rad;
      using Stepper = odeint::runge_kutta_fehlberg78<std::array<double, 8>>;
      odeint::controlled_runge_kutta<Stepper> stepper(
          odeint::default_error_checker<double, odeint::array_algebra, odeint::default_operations>(1e-14, 1e-13));
      double t = 0.0, max_err = 0.0, max_mag = 0.0;
      for (int i = 1; i <= 50; ++i) {
        const double t_next = 0.005 * i;
        odeint::integrate_adaptive(stepper, rhs, y, t, t_next, 1e-5);
        t = t_next;
        const NoseAngles direct = nose_from(y, rocket.spin_rate_rad_s, t);
        const NoseAngles closed = model.nose_angles(p, t);
        max_err = std::max({max_err, std::abs(direct.pitch_rad - closed.pitch_rad),
                            std::abs(direct.yaw_rad - closed.yaw_rad)});
        max_mag = std::max({max_mag, std::abs(direct.pitch_rad), std::abs(direct.yaw_rad)});
        // The state itself, too (Theta, Psi, x).
        const TwoBodyModel::State st = model.state(p, t);
        Vector6 x_direct;
        for (int k = 0; k < 6; ++k) x_direct(k) = y[k];
        CHECK((st.x - x_direct).norm() < 1e-8 * x_direct.norm());
        CHECK(std::hypot(st.Theta_rad - y[6], st.Psi_rad - y[7]) < 1e-8 * max_mag);
      }
      INFO(name << " trial " << trial << " max |closed - direct| = " << max_err << " rad of " << max_mag);
      CHECK(max_err < 1e-8 * max_mag);
    }
  }
}

TEST_CASE("influence functions are the linear response to each parameter", "[two_body]") {
  const TwoBodyModel model(rocket_preset("gem8"));
  const Params p = paper_gem8_lsq();
  std::vector<double> t_s;
  for (int i = 0; i < 40; ++i) t_s.push_back(0.0061 * i);
  Eigen::MatrixXd pitch(t_s.size(), kNumParams), yaw(t_s.size(), kNumParams);
  model.influence(t_s, pitch, yaw);
  for (std::size_t i = 0; i < t_s.size(); ++i) {
    const NoseAngles n = model.nose_angles(p, t_s[i]);
    CHECK(pitch.row(i).dot(p) == Approx(n.pitch_rad).margin(1e-13));
    CHECK(yaw.row(i).dot(p) == Approx(n.yaw_rad).margin(1e-13));
  }
}

TEST_CASE("nose angles and rates at EOG equal the requested values (Eq. 6 inverted)", "[two_body]") {
  std::mt19937 rng(7);
  for (const char* name : {"gem7", "gem8"}) {
    const Rocket rocket = rocket_preset(name);
    const TwoBodyModel model(rocket);
    for (int trial = 0; trial < 10; ++trial) {
      const Params p = random_params(rng);
      const NoseAngles n0 = model.nose_angles(p, 0.0);
      CHECK(std::abs(n0.pitch_rad - p(kThetaN0)) < 1e-10 * 1e-3);
      CHECK(std::abs(n0.yaw_rad - p(kPsiN0)) < 1e-10 * 1e-3);
      const Complex rate = nose_rate(model.state(p, 0.0), rocket.spin_rate_rad_s, 0.0);
      CHECK(std::abs(rate.real() - p(kThetaRateN0)) < 1e-10);
      CHECK(std::abs(rate.imag() - p(kPsiRateN0)) < 1e-10);
      // P and Q on the launch line: body 1's Euler angles are -theta/k2 (Eq. 6g, 6h), so the
      // mass-weighted transverse offset of P and Q vanishes; check Q's offset directly:
      // Q = P + d1 (body-1 axis) + d2 (body-2 axis) has zero transverse part.
      const DerivedQuantities q = derive(rocket);
      const TwoBodyModel::State st = model.state(p, 0.0);
      const double body1_pitch = st.Theta_rad, body2_pitch = n0.pitch_rad;
      CHECK(std::abs(q.d1_m * body1_pitch + q.d2_m * body2_pitch) < 1e-15);
      // And at a later time the rate from the state matches a finite difference.
      const double t = 0.0731, h = 1e-6;
      const NoseAngles a = model.nose_angles(p, t - h), b = model.nose_angles(p, t + h);
      const Complex r = nose_rate(model.state(p, t), rocket.spin_rate_rad_s, t);
      CHECK((b.pitch_rad - a.pitch_rad) / (2 * h) == Approx(r.real()).margin(2e-6));
      CHECK((b.yaw_rad - a.yaw_rad) / (2 * h) == Approx(r.imag()).margin(2e-6));
    }
  }
}

TEST_CASE("precession-mode frequency is I_A Omega1 / I_T", "[two_body]") {
  for (const char* name : {"gem7", "gem8"}) {
    const Rocket rocket = rocket_preset(name);
    const DerivedQuantities q = derive(rocket);
    const double lambda_hz = q.I_A_kg_m2 * rocket.spin_rate_rad_s / q.I_T_kg_m2 / (2 * std::numbers::pi);
    const auto modes = TwoBodyModel(rocket).modes();
    REQUIRE(modes.size() == 3);
    CHECK(modes[0].kind == "precession");
    CHECK(modes[0].inertial_frequency_hz == Approx(lambda_hz).epsilon(0.02));
    CHECK(modes[0].damping_ratio < 1e-4);  // "very lightly damped"
    CHECK(modes[1].kind == "bending");
    CHECK(modes[2].kind == "bending");
  }
}

TEST_CASE("non-spinning hinge frequency equals an independent Lagrangian", "[two_body]") {
  // Lagrangian in absolute rotations a1, a2 of the two bodies about the joint, with the
  // joint's translation eliminated by zero total momentum: T = 1/2 qdot' M qdot,
  // V = 1/2 k (a2 - a1)^2. With rank-one stiffness the nonzero eigenvalue is k e' M^-1 e.
  for (const char* name : {"gem7", "gem8"}) {
    Rocket rocket = rocket_preset(name);
    rocket.spin_rate_rad_s = 0.0;
    rocket.thrust_N = 0.0;
    rocket.damping_N_m_s_per_rad = 0.0;
    const double m1 = rocket.body1.mass_kg, m2 = rocket.body2.mass_kg, m = m1 + m2;
    const double l1 = rocket.body1.l_m, r2 = rocket.body2.r_m;
    Eigen::Matrix2d M;
    M << rocket.body1.transverse_inertia_kg_m2 + m1 * l1 * l1 - m1 * m1 * l1 * l1 / m, m1 * l1 * m2 * r2 / m,
        m1 * l1 * m2 * r2 / m, rocket.body2.transverse_inertia_kg_m2 + m2 * r2 * r2 - m2 * m2 * r2 * r2 / m;
    const Eigen::Vector2d e(-1.0, 1.0);
    const double omega_expected = std::sqrt(rocket.stiffness_N_m_per_rad * e.dot(M.inverse() * e));

    const LinearMatrices mats = linear_matrices(rocket);
    const Eigen::VectorXcd s = Eigen::EigenSolver<Matrix6>(mats.I.lu().solve(mats.B)).eigenvalues();
    double omega_max = 0.0;
    for (int k = 0; k < 6; ++k) omega_max = std::max(omega_max, std::abs(s(k).imag()));
    CHECK(omega_max == Approx(omega_expected).epsilon(1e-10));
  }
}

TEST_CASE("rigid rows of Eq. (1) conserve the transverse angular momentum", "[two_body]") {
  // Without thrust, G = e^{i Phi} H_perp - i I_A Omega1 (Theta + i Psi) is the inertial
  // transverse angular momentum about C (docs §4), with H_perp from the body-axes state.
  Rocket rocket = rocket_preset("gem8");
  rocket.thrust_N = 0.0;
  const TwoBodyModel model(rocket);
  const DerivedQuantities q = derive(rocket);
  const double J2 = rocket.body2.transverse_inertia_kg_m2, A2 = rocket.body2.axial_inertia_kg_m2;
  const double r2 = rocket.body2.r_m, L = rocket.body1.l_m + r2, W = rocket.spin_rate_rad_s;
  const Params p = paper_gem8_lsq();
  auto G = [&](double t) {
    const TwoBodyModel::State st = model.state(p, t);
    const Complex w(st.x(0), st.x(1)), u(st.x(2), st.x(3)), h(st.x(4), st.x(5));
    const Complex H = q.I_T_kg_m2 * w + (J2 + q.sigma_kg * r2 * L) * u +
                      Complex(0, W) * (J2 - A2 + q.sigma_kg * r2 * L) * h;
    return std::exp(Complex(0, W * t)) * H - Complex(0, q.I_A_kg_m2 * W) * Complex(st.Theta_rad, st.Psi_rad);
  };
  const Complex G0 = G(0.0);
  for (double t : {0.01, 0.05, 0.13, 0.25}) CHECK(std::abs(G(t) - G0) < 1e-10 * std::abs(G0));
}

TEST_CASE("thrust misalignment as a force at P differs from the pure-couple reading", "[two_body]") {
  // The paper's Eq. (3) loads only the rigid rows; the force at P also bends the rocket.
  // For GEM 8 the two readings differ by a few hundredths of a mrad (issue 2).
  const Rocket rocket = rocket_preset("gem8");
  const TwoBodyModel at_p(rocket, ThrustModel::kForceAtP), couple(rocket, ThrustModel::kPureCouple);
  Params p = Params::Zero();
  p(kAlphaY) = 0.685e-3;
  p(kAlphaZ) = 3.214e-3;
  double max_diff = 0.0;
  for (double t = 0.0; t <= 0.25; t += 0.0005) {
    const NoseAngles a = at_p.nose_angles(p, t), b = couple.nose_angles(p, t);
    max_diff = std::max(max_diff, std::hypot(a.pitch_rad - b.pitch_rad, a.yaw_rad - b.yaw_rad));
  }
  CHECK(max_diff > 0.01e-3);
  CHECK(max_diff < 0.1e-3);
  // Both have the same rigid-body torque F_T l_C alpha: the rigid rows of T agree.
  CHECK(at_p.matrices().T_alpha.topRows<2>().isApprox(couple.matrices().T_alpha.topRows<2>()));
  const double torque = rocket.thrust_N * derive(rocket).l_C_m;
  CHECK(at_p.matrices().T_alpha(0, 0) == Approx(-torque));  // (0, -alpha_y F_T l_C, ...)
  CHECK(at_p.matrices().T_alpha(1, 1) == Approx(-torque));  // (..., -alpha_z F_T l_C)
}

TEST_CASE("a rocket that does not spin is refused by the closed form", "[two_body]") {
  Rocket rocket = rocket_preset("gem8");
  rocket.spin_rate_rad_s = 0.0;
  CHECK_THROWS_AS(TwoBodyModel(rocket), ModelError);
}

TEST_CASE("influence of general linear inputs reproduces the parameter influences", "[two_body]") {
  const TwoBodyModel model(rocket_preset("gem7"));
  std::vector<LinearInput> inputs;
  for (int j = 0; j < kNumParams; ++j) inputs.push_back(model.parameter_input(j));
  // A seventh input: a state that Eq. (6) cannot produce (extra rigid rate), which must
  // superpose linearly with the others.
  LinearInput extra;
  extra.x0(0) = 0.01;
  inputs.push_back(extra);
  std::vector<double> t_s = {0.0, 0.013, 0.1, 0.2499};
  Eigen::MatrixXd p1(4, 6), y1(4, 6), p2(4, 7), y2(4, 7);
  model.influence(t_s, p1, y1);
  model.influence(inputs, t_s, p2, y2);
  CHECK((p2.leftCols(6) - p1).cwiseAbs().maxCoeff() < 1e-12);
  CHECK((y2.leftCols(6) - y1).cwiseAbs().maxCoeff() < 1e-12);
  // The extra rigid rate: at t = 0 it moves nothing, later the nose drifts in pitch.
  CHECK(std::abs(p2(0, 6)) < 1e-15);
  CHECK(p2(1, 6) == Approx(0.01 * 0.013).epsilon(0.2));
}

TEST_CASE("the shared model of a rocket is built once and answers as a model built anew", "[two_body]") {
  const Rocket gem8 = rocket_preset("gem8");
  const std::shared_ptr<const TwoBodyModel> shared = shared_two_body_model(gem8);
  // The candidates of a diagnosis ask for the model of one rocket many times: one instance.
  CHECK(shared_two_body_model(Rocket(gem8)).get() == shared.get());
  Rocket stiffer = gem8;
  stiffer.stiffness_N_m_per_rad = std::nextafter(stiffer.stiffness_N_m_per_rad, 2e6);
  const std::shared_ptr<const TwoBodyModel> other = shared_two_body_model(stiffer);
  CHECK(other.get() != shared.get());
  CHECK(other->rocket().stiffness_N_m_per_rad == stiffer.stiffness_N_m_per_rad);

  const TwoBodyModel fresh(gem8);
  const Params p = paper_gem8_lsq();
  for (double t_s : {0.0, 0.05, 0.25}) {
    const NoseAngles a = shared->nose_angles(p, t_s), b = fresh.nose_angles(p, t_s);
    CHECK(a.pitch_rad == b.pitch_rad);
    CHECK(a.yaw_rad == b.yaw_rad);
  }
  CHECK(shared->momentum_c_factor() == fresh.momentum_c_factor());
}
