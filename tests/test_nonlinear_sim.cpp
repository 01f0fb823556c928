// Tests of the nonlinear two-rigid-body simulation (include/lever/nonlinear_sim.hpp).
#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "lever/errors.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/nonlinear_sim.hpp"
#include "lever/model/rocket.hpp"
#include "support/paper_values.hpp"

using lever::NonlinearOptions;
using lever::NonlinearSample;
using lever::Params;
using lever::Rocket;
namespace nl = lever::nonlinear;

namespace {

/// The seed paper's GEM 8 least-squares estimate (rad, rad/s), with or without misalignment.
Params paper_params(bool with_alpha) {
  Params p = lever::test::paper_gem8_lsq();
  if (!with_alpha) p(lever::kAlphaY) = p(lever::kAlphaZ) = 0.0;
  return p;
}

/// Far outside the linear range: 0.2 rad nose pitch, rates of several rad/s.
Params large_params() {
  Params p;
  p << 0.2, -0.05, 5.0, -3.0, 0.0, 0.0;
  return p;
}

std::vector<double> grid(double t_end, int n) {
  std::vector<double> t;
  for (int i = 0; i <= n; ++i) t.push_back(t_end * i / n);
  return t;
}

Rocket without_thrust(Rocket r) {
  r.thrust_N = 0.0;
  return r;
}

double max_rel_H_drift(const std::vector<NonlinearSample>& s) {
  const Eigen::Vector3d H0 = s.front().angular_momentum_N_m_s;
  double worst = 0;
  for (const auto& x : s) worst = std::max(worst, (x.angular_momentum_N_m_s - H0).norm() / H0.norm());
  return worst;
}

struct Case {
  std::string rocket;
  Params p;
};

std::vector<Case> cases() {
  return {{"gem8", paper_params(false)}, {"gem8", large_params()}, {"gem7", paper_params(false)},
          {"gem7", large_params()}};
}

}  // namespace

TEST_CASE("nonlinear: angular momentum about the mass centre is conserved without thrust", "[nonlinear]") {
  for (const Case& c : cases()) {
    const Rocket r = without_thrust(lever::rocket_preset(c.rocket));
    const auto s = lever::simulate_nonlinear(r, c.p, grid(0.25, 250));
    INFO(c.rocket << " Theta_n0 = " << c.p(0));
    REQUIRE(s.size() == 251);
    CHECK(max_rel_H_drift(s) < 1e-8);
    // The motion is not trivial: the nose moves and the joint bends.
    CHECK(std::abs(s.back().pitch_rad - s.front().pitch_rad) > 1e-3);
  }
}

TEST_CASE("nonlinear: thrust at P changes the angular momentum about the mass centre", "[nonlinear]") {
  // Control for the conservation test: with thrust (and misalignment) H is not conserved.
  const Rocket r = lever::rocket_preset("gem8");
  const auto s = lever::simulate_nonlinear(r, paper_params(true), grid(0.25, 50));
  CHECK(max_rel_H_drift(s) > 1e-4);
}

TEST_CASE("nonlinear: energy is conserved without damping and decreases with damping", "[nonlinear]") {
  for (const Case& c : cases()) {
    INFO(c.rocket << " Theta_n0 = " << c.p(0));
    Rocket r = without_thrust(lever::rocket_preset(c.rocket));
    {
      Rocket undamped = r;
      undamped.damping_N_m_s_per_rad = 0.0;
      const auto s = lever::simulate_nonlinear(undamped, c.p, grid(0.25, 250));
      double worst = 0;
      for (const auto& x : s) worst = std::max(worst, std::abs(x.energy_J / s.front().energy_J - 1.0));
      CHECK(worst < 1e-8);
    }
    {
      REQUIRE(r.damping_N_m_s_per_rad > 0);
      const auto s = lever::simulate_nonlinear(r, c.p, grid(0.25, 500));
      const double E0 = s.front().energy_J;
      int increases = 0;
      for (std::size_t i = 1; i < s.size(); ++i) {
        if (s[i].energy_J > s[i - 1].energy_J + 1e-13 * E0) ++increases;
      }
      CHECK(increases == 0);
      CHECK(s.back().energy_J < E0 * (1.0 - 1e-6));
    }
  }
}

TEST_CASE("nonlinear: the joint constraints do not drift", "[nonlinear]") {
  std::vector<Case> all = cases();
  all.push_back({"gem8", paper_params(true)});
  for (const Case& c : all) {
    INFO(c.rocket << " Theta_n0 = " << c.p(0));
    for (bool thrust : {true, false}) {
      Rocket r = lever::rocket_preset(c.rocket);
      if (!thrust) r.thrust_N = 0.0;
      const auto s = lever::simulate_nonlinear(r, c.p, grid(0.25, 125));
      double gap = 0, twist = 0;
      for (const auto& x : s) {
        gap = std::max(gap, x.joint_gap_m);
        twist = std::max(twist, std::abs(x.twist_residual));
      }
      CHECK(gap < 1e-9);
      CHECK(twist < 1e-9);
    }
  }
}

TEST_CASE("nonlinear: the end-of-guidance state reproduces the requested nose angles and rates",
          "[nonlinear]") {
  std::vector<Case> all = cases();
  all.push_back({"gem8", paper_params(true)});
  for (const Case& c : all) {
    INFO(c.rocket << " Theta_n0 = " << c.p(0));
    const Rocket r = lever::rocket_preset(c.rocket);
    const nl::NonlinearSystem sys(r, c.p);
    const nl::State x0 = sys.eog_state();
    const NonlinearSample s0 = sys.sample(x0, 0.0);
    CHECK(std::abs(s0.pitch_rad - c.p(lever::kThetaN0)) < 1e-14);
    CHECK(std::abs(s0.yaw_rad - c.p(lever::kPsiN0)) < 1e-14);
    // P at the origin; P and Q on the X axis, with no transverse velocity.
    CHECK(sys.position_P(x0).norm() < 1e-14);
    CHECK(sys.position_Q(x0).tail<2>().norm() < 1e-14);
    CHECK(sys.position_Q(x0).x() > 2.0);
    CHECK(sys.velocity_P(x0).norm() < 1e-13);
    CHECK(sys.velocity_Q(x0).tail<2>().norm() < 1e-13);
    // Body-1 spin and both constraints at position and velocity level.
    const Eigen::Vector3d w1{x0[nl::kOmega], x0[nl::kOmega + 1], x0[nl::kOmega + 2]};
    CHECK(w1.x() == Approx(r.spin_rate_rad_s).epsilon(1e-14));
    const nl::Constraints con = sys.constraints(x0);
    CHECK(con.gap_m.norm() < 1e-14);
    CHECK(std::abs(con.twist) < 1e-15);
    CHECK(con.gap_rate_m_s.norm() < 1e-13);
    CHECK(std::abs(con.twist_rate_form) < 1e-13);

    // Nose rates by central differences of the simulated nose angles over +-1e-6 s.
    const double h = 1e-6;
    const std::vector<double> fwd{h}, bwd{-h};
    nl::State xf = x0, xb = x0;
    const NonlinearSample sf = sys.sample(nl::integrate(sys, xf, 0.0, fwd).front(), h);
    const NonlinearSample sb = sys.sample(nl::integrate(sys, xb, 0.0, bwd).front(), -h);
    const double pitch_rate = (sf.pitch_rad - sb.pitch_rad) / (2 * h);
    const double yaw_rate = (sf.yaw_rad - sb.yaw_rad) / (2 * h);
    CHECK(pitch_rate == Approx(c.p(lever::kThetaRateN0)).epsilon(1e-6));
    CHECK(yaw_rate == Approx(c.p(lever::kPsiRateN0)).epsilon(1e-6));
  }
}

TEST_CASE("nonlinear: to first order the end-of-guidance state is the seed paper's Eq. (6)", "[nonlinear]") {
  for (const std::string name : {"gem8", "gem7"}) {
    const Rocket r = lever::rocket_preset(name);
    const lever::DerivedQuantities d = lever::derive(r);
    const Params p = paper_params(true);
    const nl::NonlinearSystem sys(r, p);
    const nl::State x = sys.eog_state();
    const Eigen::Quaterniond q1(x[nl::kQuat], x[nl::kQuat + 1], x[nl::kQuat + 2], x[nl::kQuat + 3]);
    const Eigen::Quaterniond q2(x[nl::kBody2 + nl::kQuat], x[nl::kBody2 + nl::kQuat + 1],
                                x[nl::kBody2 + nl::kQuat + 2], x[nl::kBody2 + nl::kQuat + 3]);
    const Eigen::Vector3d w1{x[nl::kOmega], x[nl::kOmega + 1], x[nl::kOmega + 2]};
    const Eigen::Vector3d w2{x[nl::kBody2 + nl::kOmega], x[nl::kBody2 + nl::kOmega + 1],
                             x[nl::kBody2 + nl::kOmega + 2]};
    const Eigen::Vector3d wr = (q1.conjugate() * q2).toRotationMatrix() * w2 - w1;
    const NonlinearSample s = sys.sample(x, 0.0);
    const double Th = p(0), Ps = p(1), dTh = p(2), dPs = p(3), W = r.spin_rate_rad_s;
    // Eq. (6a-f); rates to 1e-3 rad/s (second-order terms are ~ Omega1 theta^2).
    CHECK(w1.y() == Approx(-(d.k1 / d.k2) * dTh).margin(1e-3));
    CHECK(w1.z() == Approx(-(d.k1 / d.k2) * dPs).margin(1e-3));
    CHECK(wr.y() == Approx(d.k1 * (dTh + W * Ps)).margin(1e-3));
    CHECK(wr.z() == Approx(d.k1 * (dPs - W * Th)).margin(1e-3));
    CHECK(s.theta_rad.y() == Approx(d.k1 * Th).margin(1e-8));
    CHECK(s.theta_rad.z() == Approx(d.k1 * Ps).margin(1e-8));
    // Eq. (6g-h): body-1 Euler angles (small).
    CHECK(-std::asin(s.body1_axis.z()) == Approx(-d.k1 * Th / d.k2).margin(1e-8));
    CHECK(std::atan2(s.body1_axis.y(), s.body1_axis.x()) == Approx(-d.k1 * Ps / d.k2).margin(1e-8));
  }
}

namespace {

/// Derivative of f(x + s dx) at s = 0 by the fourth-order central stencil.
template <class F>
auto directional_derivative(const nl::State& x, const nl::State& dx, double h, F f) {
  auto at = [&](double s) {
    nl::State y = x;
    for (int i = 0; i < nl::kStateSize; ++i) y[i] += s * dx[i];
    return f(y);
  };
  return ((at(-2 * h) - 8 * at(-h) + 8 * at(h) - at(2 * h)) / (12 * h)).eval();
}

/// d/dt of the constraint functions along the flow at x: the velocity forms must be the time
/// derivatives of the position constraints, and the velocity forms must have zero derivative
/// (that is what the acceleration-level rows enforce), whatever the state.
void check_constraint_derivatives(const nl::NonlinearSystem& sys, const nl::State& x, double t) {
  nl::State f;
  sys(x, f, t);
  const double h = 1e-5;
  const nl::Constraints c = sys.constraints(x);
  const Eigen::Vector3d dgap = directional_derivative(x, f, h, [&](const nl::State& y) {
    return Eigen::Vector3d(sys.constraints(y).gap_m);
  });
  const Eigen::Matrix<double, 1, 1> dtwist = directional_derivative(x, f, h, [&](const nl::State& y) {
    return Eigen::Matrix<double, 1, 1>(sys.constraints(y).twist);
  });
  const Eigen::Vector3d dgap_rate = directional_derivative(x, f, h, [&](const nl::State& y) {
    return Eigen::Vector3d(sys.constraints(y).gap_rate_m_s);
  });
  const Eigen::Matrix<double, 1, 1> dtwist_rate = directional_derivative(x, f, h, [&](const nl::State& y) {
    return Eigen::Matrix<double, 1, 1>(sys.constraints(y).twist_rate_form);
  });
  // Scales: the accelerations of the bodies (a wrong acceleration-level row is off by terms of
  // this size) and the angular accelerations.
  const lever::nonlinear::Accelerations acc = sys.accelerations(x, t);
  const double lin_scale = acc.a1.norm() + acc.a2.norm() + acc.domega1.norm() + acc.domega2.norm() + 1.0;
  INFO("t = " << t << ", |dgap/dt - gap_rate| = " << (dgap - c.gap_rate_m_s).norm()
              << ", |d gap_rate/dt| = " << dgap_rate.norm() << ", |d twist/dt - n.w/2| = "
              << std::abs(dtwist(0) - 0.5 * c.twist_rate_form) << ", |d (n.w)/dt| = " << std::abs(dtwist_rate(0))
              << ", scale = " << lin_scale);
  CHECK((dgap - c.gap_rate_m_s).norm() < 1e-9 * (1.0 + c.gap_rate_m_s.norm()));
  CHECK(std::abs(dtwist(0) - 0.5 * c.twist_rate_form) < 1e-9 * (1.0 + std::abs(c.twist_rate_form)));
  CHECK(dgap_rate.norm() < 1e-9 * lin_scale);
  CHECK(std::abs(dtwist_rate(0)) < 1e-9 * lin_scale);
}

}  // namespace

TEST_CASE("nonlinear: constraint velocity and acceleration forms match finite differences", "[nonlinear]") {
  SECTION("arbitrary states that violate the constraints") {
    std::mt19937 gen(20240601);
    std::normal_distribution<double> g(0.0, 1.0);
    const Rocket r = lever::rocket_preset("gem8");
    const nl::NonlinearSystem sys(r, paper_params(true));
    for (int trial = 0; trial < 5; ++trial) {
      nl::State x;
      for (double& v : x) v = g(gen);
      for (int o : {nl::kQuat, nl::kBody2 + nl::kQuat}) {
        const double norm =
            std::sqrt(x[o] * x[o] + x[o + 1] * x[o + 1] + x[o + 2] * x[o + 2] + x[o + 3] * x[o + 3]);
        for (int i = 0; i < 4; ++i) x[o + i] /= norm;
      }
      x[nl::kOmega] += r.spin_rate_rad_s;
      x[nl::kBody2 + nl::kOmega] += r.spin_rate_rad_s;
      const nl::Constraints c = sys.constraints(x);
      REQUIRE(c.gap_m.norm() > 0.1);  // really off the constraint manifold
      REQUIRE(std::abs(c.twist_rate_form) > 1e-3);
      check_constraint_derivatives(sys, x, 0.1 * trial);
    }
  }
  SECTION("along thrusting trajectories") {
    for (const Case& c : {Case{"gem8", paper_params(true)}, Case{"gem7", large_params()}}) {
      const Rocket r = lever::rocket_preset(c.rocket);
      const nl::NonlinearSystem sys(r, c.p);
      nl::State x = sys.eog_state();
      const std::vector<double> t{0.0, 0.01, 0.05, 0.1, 0.2};
      const auto states = nl::integrate(sys, x, 0.0, t);
      for (std::size_t i = 0; i < t.size(); ++i) check_constraint_derivatives(sys, states[i], t[i]);
    }
  }
}

TEST_CASE("nonlinear: a very stiff joint gives the torque-free axisymmetric rigid body", "[nonlinear]") {
  // With theta(0) = 0 (zero nose angles) and k -> infinity the two bodies move as one rigid body
  // with I_A = A1 + A2 and I_T = J1 + J2 + sigma (l1 + r2)^2 about C. Its symmetry axis b cones
  // about the constant H at the rate |H| / I_T (= I_A Omega1 / I_T for a small cone):
  // db/dt = (H / I_T) x b.
  struct RigidCase {
    std::string rocket;
    double t_end_s;
    double tol_stiff;  // max nose-axis error at k = 1e10
  };
  // The cost grows as t_end sqrt(k) (explicit RK at the stability limit of the ~10 kHz joint
  // mode), hence the short spans; the rigid coning over them is still ~0.03..0.06 rad.
  for (const RigidCase& rc : {RigidCase{"gem8", 0.5, 4e-6}, RigidCase{"gem7", 0.25, 4e-6}}) {
    INFO(rc.rocket);
    Rocket r = without_thrust(lever::rocket_preset(rc.rocket));
    const lever::DerivedQuantities d = lever::derive(r);
    Params p;
    p << 0.0, 0.0, -0.387, 0.1285, 0.0, 0.0;
    const std::vector<double> t{0.0, rc.t_end_s};
    auto deviation = [&](double stiffness) {
      Rocket rr = r;
      rr.stiffness_N_m_per_rad = stiffness;
      const auto s = lever::simulate_nonlinear(rr, p, t);
      const Eigen::Vector3d H = s[0].angular_momentum_N_m_s;
      const double rate = H.norm() / d.I_T_kg_m2;
      // Precession rate of the paper (small-cone form) within the cone's correction.
      CHECK(rate == Approx(d.I_A_kg_m2 * r.spin_rate_rad_s / d.I_T_kg_m2).epsilon(0.2));
      const Eigen::Vector3d b = Eigen::AngleAxisd(rate * rc.t_end_s, H.normalized()) * s[0].nose_axis;
      CHECK((b - s[0].nose_axis).norm() > 0.02);  // the rigid-body coning is large
      return (s[1].nose_axis - b).norm();
    };
    const double stiff = deviation(1e10);
    const double nominal = deviation(r.stiffness_N_m_per_rad);
    INFO("nose-axis deviation from the rigid body: k = 1e10: " << stiff << ", nominal k: " << nominal);
    CHECK(stiff < rc.tol_stiff);
    CHECK(nominal > 20 * stiff);  // the flexible rocket is measurably not rigid
  }
}

TEST_CASE("nonlinear: thrust at P balances linear and angular momentum of the system", "[nonlinear]") {
  // Internal joint loads cancel: m1 a1 + m2 a2 = F and dH/dt about the mass centre C equals
  // (P - C) x F, with F = F_T R1 (1, alpha_z, -alpha_y)/|.| the thrust (formats.md section 3).
  for (const Case& c : {Case{"gem8", paper_params(true)}, Case{"gem7", large_params()}}) {
    Rocket r = lever::rocket_preset(c.rocket);
    Params p = c.p;
    p(lever::kAlphaY) = 0.02;  // large misalignment: a wrong thrust moment shows clearly
    p(lever::kAlphaZ) = -0.03;
    const nl::NonlinearSystem sys(r, p);
    nl::State x = sys.eog_state();
    const std::vector<double> t{0.0, 0.03, 0.12};
    const auto states = nl::integrate(sys, x, 0.0, t);
    const double m1 = r.body1.mass_kg, m2 = r.body2.mass_kg;
    const Eigen::Vector3d J1(r.body1.axial_inertia_kg_m2, r.body1.transverse_inertia_kg_m2,
                             r.body1.transverse_inertia_kg_m2);
    const Eigen::Vector3d J2(r.body2.axial_inertia_kg_m2, r.body2.transverse_inertia_kg_m2,
                             r.body2.transverse_inertia_kg_m2);
    for (std::size_t i = 0; i < t.size(); ++i) {
      const nl::State& y = states[i];
      auto v3 = [&](int o) { return Eigen::Vector3d(y[o], y[o + 1], y[o + 2]); };
      auto qt = [&](int o) { return Eigen::Quaterniond(y[o], y[o + 1], y[o + 2], y[o + 3]).normalized(); };
      const Eigen::Matrix3d R1 = qt(nl::kQuat).toRotationMatrix();
      const Eigen::Matrix3d R2 = qt(nl::kBody2 + nl::kQuat).toRotationMatrix();
      const Eigen::Vector3d x1 = v3(nl::kPos), x2 = v3(nl::kBody2 + nl::kPos);
      const Eigen::Vector3d w1 = v3(nl::kOmega), w2 = v3(nl::kBody2 + nl::kOmega);
      const nl::Accelerations a = sys.accelerations(y, t[i]);
      const Eigen::Vector3d F =
          r.thrust_N * R1 * Eigen::Vector3d(1.0, p(lever::kAlphaZ), -p(lever::kAlphaY)).normalized();
      CHECK((m1 * a.a1 + m2 * a.a2 - F).norm() < 1e-9 * F.norm());
      const Eigen::Vector3d xC = (m1 * x1 + m2 * x2) / (m1 + m2);
      const Eigen::Vector3d aC = (m1 * a.a1 + m2 * a.a2) / (m1 + m2);
      // dH/dt = sum R_j (J_j dw_j + w_j x J_j w_j) + m_j (x_j - xC) x (a_j - aC).
      const Eigen::Vector3d dH =
          R1 * (J1.cwiseProduct(a.domega1) + w1.cross(J1.cwiseProduct(w1))) +
          R2 * (J2.cwiseProduct(a.domega2) + w2.cross(J2.cwiseProduct(w2))) + m1 * (x1 - xC).cross(a.a1 - aC) +
          m2 * (x2 - xC).cross(a.a2 - aC);
      const Eigen::Vector3d moment = (sys.position_P(y) - xC).cross(F);
      INFO(c.rocket << " t = " << t[i] << " dH/dt = " << dH.transpose()
                    << ", (P - C) x F = " << moment.transpose());
      CHECK((dH - moment).norm() < 1e-8 * moment.norm());
    }
  }
}

TEST_CASE("nonlinear: the spin torque T_A about x1 changes H by its impulse", "[nonlinear]") {
  // Thrust 0: dH/dt = T_A e1(t), so H(t) - H(0) = T_A * integral of the body-1 axis.
  const Rocket r = without_thrust(lever::rocket_preset("gem8"));
  NonlinearOptions opt;
  opt.spin_torque_N_m = 12.0;
  const auto s = lever::simulate_nonlinear(r, paper_params(false), grid(0.05, 500), opt);
  Eigen::Vector3d impulse = Eigen::Vector3d::Zero();
  for (std::size_t i = 1; i < s.size(); ++i) {
    impulse += 0.5 * (s[i].t_s - s[i - 1].t_s) * opt.spin_torque_N_m * (s[i].body1_axis + s[i - 1].body1_axis);
  }
  const Eigen::Vector3d dH = s.back().angular_momentum_N_m_s - s.front().angular_momentum_N_m_s;
  INFO("dH = " << dH.transpose() << ", impulse = " << impulse.transpose());
  CHECK((dH - impulse).norm() < 1e-6 * impulse.norm());
  // Eq. (2): the spin rate grows at about T_A / I_A.
  const double dspin = s.back().omega1_rad_s.dot(s.back().body1_axis) -
                       s.front().omega1_rad_s.dot(s.front().body1_axis);
  CHECK(dspin == Approx(opt.spin_torque_N_m * 0.05 / lever::derive(r).I_A_kg_m2).epsilon(0.02));
}

TEST_CASE("nonlinear: the shipped GEM 8 data are this physics plus 0.1 mrad noise", "[nonlinear]") {
  // datasets/gem8/README.md: an independent nonlinear simulation with these truths, Gaussian
  // noise sigma = 0.10 mrad. Our simulation with the same truths must leave residuals with an
  // RMS of about 0.1 mrad and nothing beyond ~4 sigma.
  const auto rec = lever::read_lever_csv(std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv");
  const Rocket r = lever::rocket_preset("gem8");
  const Params p = paper_params(true);
  double sum2 = 0, worst = 0;
  int n = 0;
  for (int channel = 0; channel < 2; ++channel) {
    const lever::Channel& ch = channel == 0 ? rec.pitch : rec.yaw;
    std::vector<double> t;
    for (double ms : ch.time_ms) t.push_back((ms - rec.t_eog_ms) * 1e-3);
    const auto s = lever::simulate_nonlinear(r, p, t);
    for (std::size_t i = 0; i < t.size(); ++i) {
      const double model_mrad = 1e3 * (channel == 0 ? s[i].pitch_rad : s[i].yaw_rad);
      const double res = ch.value_mrad[i] - model_mrad;
      sum2 += res * res;
      worst = std::max(worst, std::abs(res));
      ++n;
    }
  }
  const double rms = std::sqrt(sum2 / n);
  INFO("residual RMS " << rms << " mrad, max " << worst << " mrad over " << n << " samples");
  CHECK(n == 47);
  CHECK(rms > 0.06);
  CHECK(rms < 0.14);
  CHECK(worst < 0.4);
}

TEST_CASE("nonlinear: invalid sample times are rejected", "[nonlinear]") {
  const Rocket r = lever::rocket_preset("gem8");
  const std::vector<double> unsorted{0.0, 0.02, 0.01};
  const std::vector<double> negative{-0.01, 0.0};
  CHECK_THROWS_AS(lever::simulate_nonlinear(r, paper_params(true), unsorted), lever::ModelError);
  CHECK_THROWS_AS(lever::simulate_nonlinear(r, paper_params(true), negative), lever::ModelError);
  const std::vector<double> repeated{0.0, 0.01, 0.01, 0.02};
  const auto s = lever::simulate_nonlinear(r, paper_params(true), repeated);
  REQUIRE(s.size() == 4);
  CHECK(s[1].pitch_rad == s[2].pitch_rad);
  CHECK(s[0].t_s == 0.0);
  CHECK(s[3].t_s == 0.02);
}
