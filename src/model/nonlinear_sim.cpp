// Nonlinear two-rigid-body simulation in maximal coordinates (docs/nonlinear-sim.md).
// Independent of the linear model in two_body.cpp: only Params and the rocket data are shared.
#include "lever/model/nonlinear_sim.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include "lever/model/detail/odeint.hpp"  // GCC 12 false-positive warning silenced there
#include <fmt/format.h>

#include "lever/errors.hpp"

namespace lever {
namespace nonlinear {

namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;
using Eigen::Vector4d;

Matrix3d skew(const Vector3d& a) {
  Matrix3d s;
  s << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
  return s;
}

Vector3d vec3(const State& x, int i) { return {x[i], x[i + 1], x[i + 2]}; }
void set3(State& x, int i, const Vector3d& v) {
  x[i] = v.x();
  x[i + 1] = v.y();
  x[i + 2] = v.z();
}
// Raw (possibly unnormalised) quaternion of the state; Eigen's constructor order is (w, x, y, z).
Quaterniond quat(const State& x, int i) { return Quaterniond(x[i], x[i + 1], x[i + 2], x[i + 3]); }
void set_quat(State& x, int i, const Quaterniond& q) {
  x[i] = q.w();
  x[i + 1] = q.x();
  x[i + 2] = q.y();
  x[i + 3] = q.z();
}

/// Rotation vector (axis times angle) of a unit quaternion, choosing the angle in [0, pi];
/// smooth at the identity: theta = 2 atan2(|v|, w) v / |v| -> (2/w)(1 - |v|^2/(3 w^2)) v.
Vector3d rotation_vector(const Quaterniond& q) {
  double w = q.w();
  Vector3d v = q.vec();
  if (w < 0) {
    w = -w;
    v = -v;
  }
  const double s = v.norm();
  const double f = s < 1e-6 ? (2.0 / w) * (1.0 - s * s / (3.0 * w * w)) : 2.0 * std::atan2(s, w) / s;
  return f * v;
}

}  // namespace

/// Everything the right-hand side needs about a state, with normalised attitudes.
struct NonlinearSystem::Kinematics {
  Vector3d x1, v1, w1, x2, v2, w2;  // positions, velocities (OXYZ); omegas in body axes
  Quaterniond q1, q2, qrel;         // unit; qrel = q1^* (x) q2
  Matrix3d R1, R2, Rrel;            // body -> OXYZ; Rrel: body 2 -> body 1
  Vector3d wr;                      // omega_r = Rrel w2 - w1, body-1 axes
  Vector3d n;                       // twist-constraint row: n . omega_r = 2 d(v_x)/dt
};

NonlinearSystem::Kinematics NonlinearSystem::kinematics(const State& x) const {
  Kinematics k;
  k.x1 = vec3(x, kPos);
  k.v1 = vec3(x, kVel);
  k.w1 = vec3(x, kOmega);
  k.x2 = vec3(x, kBody2 + kPos);
  k.v2 = vec3(x, kBody2 + kVel);
  k.w2 = vec3(x, kBody2 + kOmega);
  // Normalised for the rotation only; the integrated quaternion keeps its own norm.
  k.q1 = quat(x, kQuat).normalized();
  k.q2 = quat(x, kBody2 + kQuat).normalized();
  k.qrel = k.q1.conjugate() * k.q2;
  k.R1 = k.q1.toRotationMatrix();
  k.R2 = k.q2.toRotationMatrix();
  k.Rrel = k.qrel.toRotationMatrix();
  k.wr = k.Rrel * k.w2 - k.w1;
  const Vector3d v = k.qrel.vec();
  k.n = Vector3d(k.qrel.w(), v.z(), -v.y());
  return k;
}

NonlinearSystem::NonlinearSystem(const Rocket& rocket, const Params& p, const NonlinearOptions& options)
    : rocket_(rocket), p_(p), options_(options) {
  const RigidBody& b1 = rocket.body1;
  const RigidBody& b2 = rocket.body2;
  m1_ = b1.mass_kg;
  m2_ = b2.mass_kg;
  if (!(m1_ > 0) || !(m2_ > 0) || !(b1.axial_inertia_kg_m2 > 0) || !(b2.axial_inertia_kg_m2 > 0) ||
      !(b1.transverse_inertia_kg_m2 > 0) || !(b2.transverse_inertia_kg_m2 > 0)) {
    throw ModelError("nonlinear simulation: masses and inertias must be positive");
  }
  // Principal inertias about C_j in body-j axes: diag(A_j, J_j, J_j).
  // Hidden-effect hook (tilt of body 2's principal axes): J2_ = T diag(A2, J2, J2) T^T.
  J1_ = Eigen::Vector3d(b1.axial_inertia_kg_m2, b1.transverse_inertia_kg_m2, b1.transverse_inertia_kg_m2)
            .asDiagonal();
  J2_ = Eigen::Vector3d(b2.axial_inertia_kg_m2, b2.transverse_inertia_kg_m2, b2.transverse_inertia_kg_m2)
            .asDiagonal();
  if (options.imbalance_rad.squaredNorm() > 0.0) {
    // Dynamic imbalance: principal axes T = exp([eps]x) of the geometric ones, J2 = T D T^T.
    const Vector3d eps(0.0, options.imbalance_rad.x(), options.imbalance_rad.y());
    const Matrix3d T = Eigen::AngleAxisd(eps.norm(), eps.normalized()).toRotationMatrix();
    J2_ = T * J2_ * T.transpose();
  }
  J1_inv_ = J1_.inverse();
  J2_inv_ = J2_.inverse();
  a1_R_ = Vector3d(b1.l_m, 0, 0);
  a2_R_ = Vector3d(-b2.r_m, 0, 0);
  a1_P_ = Vector3d(-b1.r_m, 0, 0);
  a2_Q_ = Vector3d(b2.l_m, 0, 0);
  // A stiffness or damping factor (hidden effects) is applied to the Rocket by the caller.
  k_ = rocket.stiffness_N_m_per_rad;
  c_ = rocket.damping_N_m_s_per_rad;
  // Thrust direction in body-1 axes (formats.md section 3), applied at P.
  thrust_body1_N_ = rocket.thrust_N * Vector3d(1.0, p(kAlphaZ), -p(kAlphaY)).normalized();
}

Accelerations NonlinearSystem::accelerations(const State& x, double t) const {
  const Kinematics k = kinematics(x);

  // Applied forces (OXYZ) and torques about C_j (body-j axes), gyroscopic terms included:
  // J dw/dt = tau - w x J w.
  Vector3d F1 = Vector3d::Zero(), F2 = Vector3d::Zero();
  Vector3d tau1 = -k.w1.cross(J1_ * k.w1);
  Vector3d tau2 = -k.w2.cross(J2_ * k.w2);
  // Thrust F_T at P.
  F1 += k.R1 * thrust_body1_N_;
  tau1 += a1_P_.cross(thrust_body1_N_);
  // Spin torque T_A about x1.
  tau1.x() += options_.spin_torque_N_m;
  // Spring and damper on body 2 (reaction on body 1), in body-1 axes.
  Vector3d wr_perp = k.wr;
  wr_perp.x() = 0.0;
  const Vector3d tau_s = -k_ * rotation_vector(k.qrel) - c_ * wr_perp;
  tau2 += k.Rrel.transpose() * tau_s;
  tau1 -= tau_s;
  if (options_.aero_k_N_m_per_rad_s2 != 0.0) {
    // Static aero moment on body 1: K t^2 (e1 x X), restoring e1 toward the launch line.
    const Vector3d e1 = k.R1.col(0);
    tau1 += k.R1.transpose() * (options_.aero_k_N_m_per_rad_s2 * t * t * e1.cross(Vector3d::UnitX()));
  }

  // Constraint Jacobian G (4 x 12) acting on (a1, dw1, a2, dw2), and gamma, so that the
  // acceleration-level constraints read G acc = gamma.
  Eigen::Matrix<double, 4, 12> G = Eigen::Matrix<double, 4, 12>::Zero();
  G.block<3, 3>(0, 0) = Matrix3d::Identity();
  G.block<3, 3>(0, 3) = -k.R1 * skew(a1_R_);
  G.block<3, 3>(0, 6) = -Matrix3d::Identity();
  G.block<3, 3>(0, 9) = k.R2 * skew(a2_R_);
  G.block<1, 3>(3, 3) = -k.n.transpose();
  G.block<1, 3>(3, 9) = k.n.transpose() * k.Rrel;
  Vector4d gamma;
  gamma.head<3>() = -k.R1 * k.w1.cross(k.w1.cross(a1_R_)) + k.R2 * k.w2.cross(k.w2.cross(a2_R_));
  {
    const double qw = k.qrel.w();
    const Vector3d qv = k.qrel.vec();
    const double qw_dot = -0.5 * k.wr.dot(qv);
    const Vector3d qv_dot = 0.5 * (qw * k.wr + k.wr.cross(qv));
    const Vector3d n_dot(qw_dot, qv_dot.z(), -qv_dot.y());
    gamma(3) = -n_dot.dot(k.wr) + k.n.dot(k.w1.cross(k.Rrel * k.w2));
  }

  // M acc = f + G^T mu with M = diag(m1 I, J1, m2 I, J2): Schur complement on mu.
  Eigen::Matrix<double, 12, 1> Minv_f;
  Minv_f << F1 / m1_, J1_inv_ * tau1, F2 / m2_, J2_inv_ * tau2;
  Eigen::Matrix<double, 12, 4> Minv_Gt;
  const Eigen::Matrix<double, 12, 4> Gt = G.transpose();
  Minv_Gt.block<3, 4>(0, 0) = Gt.block<3, 4>(0, 0) / m1_;
  Minv_Gt.block<3, 4>(3, 0) = J1_inv_ * Gt.block<3, 4>(3, 0);
  Minv_Gt.block<3, 4>(6, 0) = Gt.block<3, 4>(6, 0) / m2_;
  Minv_Gt.block<3, 4>(9, 0) = J2_inv_ * Gt.block<3, 4>(9, 0);
  const Eigen::Matrix4d S = G * Minv_Gt;
  const Vector4d mu = S.ldlt().solve(gamma - G * Minv_f);
  const Eigen::Matrix<double, 12, 1> acc = Minv_f + Minv_Gt * mu;

  Accelerations out;
  out.a1 = acc.segment<3>(0);
  out.domega1 = acc.segment<3>(3);
  out.a2 = acc.segment<3>(6);
  out.domega2 = acc.segment<3>(9);
  out.joint_force_N = -mu.head<3>();
  out.twist_torque_N_m = mu(3);
  return out;
}

void NonlinearSystem::operator()(const State& x, State& dxdt, double t) const {
  const Accelerations acc = accelerations(x, t);
  const Vector3d a[2] = {acc.a1, acc.a2};
  const Vector3d dw[2] = {acc.domega1, acc.domega2};
  for (int j = 0; j < 2; ++j) {
    const int o = j * kBody2;
    set3(dxdt, o + kPos, vec3(x, o + kVel));
    set3(dxdt, o + kVel, a[j]);
    // dq/dt = 1/2 q (x) (0, omega_body) with the raw quaternion: its norm is an invariant.
    const Quaterniond q = quat(x, o + kQuat);
    const Vector3d w = vec3(x, o + kOmega);
    const Vector3d dv = 0.5 * (q.w() * w + q.vec().cross(w));
    set_quat(dxdt, o + kQuat, Quaterniond(-0.5 * q.vec().dot(w), dv.x(), dv.y(), dv.z()));
    set3(dxdt, o + kOmega, dw[j]);
  }
}

Constraints NonlinearSystem::constraints(const State& x) const {
  const Kinematics k = kinematics(x);
  Constraints c;
  c.gap_m = k.x1 + k.R1 * a1_R_ - k.x2 - k.R2 * a2_R_;
  c.twist = k.qrel.x();
  c.gap_rate_m_s = k.v1 + k.R1 * k.w1.cross(a1_R_) - k.v2 - k.R2 * k.w2.cross(a2_R_);
  c.twist_rate_form = k.n.dot(k.wr);
  return c;
}

Eigen::Vector3d NonlinearSystem::position_P(const State& x) const {
  const Kinematics k = kinematics(x);
  return k.x1 + k.R1 * a1_P_;
}
Eigen::Vector3d NonlinearSystem::position_Q(const State& x) const {
  const Kinematics k = kinematics(x);
  return k.x2 + k.R2 * a2_Q_;
}
Eigen::Vector3d NonlinearSystem::velocity_P(const State& x) const {
  const Kinematics k = kinematics(x);
  return k.v1 + k.R1 * k.w1.cross(a1_P_);
}
Eigen::Vector3d NonlinearSystem::velocity_Q(const State& x) const {
  const Kinematics k = kinematics(x);
  return k.v2 + k.R2 * k.w2.cross(a2_Q_);
}

// Over 80 lines for a reason: one derivation (docs/nonlinear-sim.md) in its order, attitude
// from the nose angles, the rates from the affine constraint system, then positions and
// velocities; split, its pieces would pass a dozen intermediate frames and vectors around.
State NonlinearSystem::eog_state() const {
  const RigidBody& b1 = rocket_.body1;
  const RigidBody& b2 = rocket_.body2;
  const double d1 = b1.l_m + b1.r_m;
  const double d2 = b2.l_m + b2.r_m;
  if (!(d1 > 0) || !(d2 > 0)) throw ModelError("nonlinear simulation: needs d1 > 0 and d2 > 0");
  const double Th_n = p_(kThetaN0);
  const double Ps_n = p_(kPsiN0);
  const double Th_n_rate = p_(kThetaRateN0);
  const double Ps_n_rate = p_(kPsiRateN0);

  // Nose axis e2 from the nose angles (pitch = -asin(e2_Z), yaw = atan2(e2_Y, e2_X)).
  const Vector3d e2(std::cos(Th_n) * std::cos(Ps_n), std::cos(Th_n) * std::sin(Ps_n), -std::sin(Th_n));
  // P at the origin, Q on the X axis: d1 e1_perp + d2 e2_perp = 0.
  const Eigen::Vector2d e1_perp = -(d2 / d1) * e2.tail<2>();
  if (!(e1_perp.squaredNorm() < 1.0) || !(e2.x() > 0)) {
    throw ModelError(fmt::format("nonlinear simulation: nose angles ({}, {}) rad cannot put P and Q "
                                 "on the launch line",
                                 Th_n, Ps_n));
  }
  const Vector3d e1(std::sqrt(1.0 - e1_perp.squaredNorm()), e1_perp.x(), e1_perp.y());
  // Body 1: 3-2-1 Euler angles (Psi, Theta, Phi = 0).
  const double Psi1 = std::atan2(e1.y(), e1.x());
  const double Theta1 = -std::asin(e1.z());
  const Quaterniond q1 = Quaterniond(Eigen::AngleAxisd(Psi1, Vector3d::UnitZ())) *
                         Quaterniond(Eigen::AngleAxisd(Theta1, Vector3d::UnitY()));
  const Matrix3d R1 = q1.toRotationMatrix();
  // Body 2: q1 (x) q_rel, q_rel the minimal rotation taking x1 to x2 (axis x1 x b, so its
  // vector part has no x1 component): q_rel ~ (1 + x1.b, x1 x b).
  const Vector3d b = R1.transpose() * e2;
  const Quaterniond qrel = Quaterniond(1.0 + b.x(), 0.0, -b.z(), b.y()).normalized();
  const Quaterniond q2 = q1 * qrel;
  const Matrix3d Rrel = qrel.toRotationMatrix();

  // Rates. Unknowns u = (omega1_y, omega1_z, omega_r,y, omega_r,z) in body-1 axes; omega_r,x
  // from the twist constraint n . omega_r = 0; omega1_x = Omega_1.
  const double Omega1 = rocket_.spin_rate_rad_s;
  const Vector3d n(qrel.w(), qrel.z(), -qrel.y());
  struct Rates {
    Vector3d W1, W2;  // inertial angular velocities
  };
  auto rates = [&](const Vector4d& u) {
    const Vector3d w1(Omega1, u(0), u(1));
    const Vector3d wr(-(n.y() * u(2) + n.z() * u(3)) / n.x(), u(2), u(3));
    return Rates{R1 * w1, R1 * (w1 + wr)};
  };
  auto residual = [&](const Vector4d& u) {
    const Rates r = rates(u);
    const Vector3d vQ_rel_P = r.W1.cross(d1 * e1) + r.W2.cross(d2 * e2);
    const Vector3d e2_dot = r.W2.cross(e2);
    const double pitch_rate = -e2_dot.z() / std::cos(Th_n);
    const double yaw_rate = (e2.x() * e2_dot.y() - e2.y() * e2_dot.x()) / (e2.x() * e2.x() + e2.y() * e2.y());
    return Vector4d(vQ_rel_P.y(), vQ_rel_P.z(), pitch_rate - Th_n_rate, yaw_rate - Ps_n_rate);
  };
  // The residual is affine in u: assemble its matrix column by column and solve.
  const Vector4d r0 = residual(Vector4d::Zero());
  Eigen::Matrix4d A;
  for (int i = 0; i < 4; ++i) A.col(i) = residual(Vector4d::Unit(i)) - r0;
  const Eigen::FullPivLU<Eigen::Matrix4d> lu(A);
  if (!lu.isInvertible()) throw ModelError("nonlinear simulation: singular end-of-guidance rate equations");
  const Rates r = rates(lu.solve(-r0));
  // An extra rigid-body rate (launcher motion) turns both bodies alike: omega_r, hence the
  // twist constraint, is unchanged, and the velocities below follow (rigid rotation about P).
  const Vector3d launcher(0.0, options_.launcher_rate_rad_s.x(), options_.launcher_rate_rad_s.y());
  const Vector3d W1 = r.W1 + launcher, W2 = r.W2 + launcher;

  // Positions and velocities with P at the origin, at rest (any X speed would do).
  const Vector3d xC1 = b1.r_m * e1;
  const Vector3d xR = d1 * e1;
  const Vector3d xC2 = xR + b2.r_m * e2;
  const Vector3d vC1 = W1.cross(b1.r_m * e1);
  const Vector3d vR = W1.cross(d1 * e1);
  const Vector3d vC2 = vR + W2.cross(b2.r_m * e2);

  State x{};
  set3(x, kPos, xC1);
  set3(x, kVel, vC1);
  set_quat(x, kQuat, q1);
  set3(x, kOmega, R1.transpose() * W1);
  set3(x, kBody2 + kPos, xC2);
  set3(x, kBody2 + kVel, vC2);
  set_quat(x, kBody2 + kQuat, q2);
  set3(x, kBody2 + kOmega, (R1 * Rrel).transpose() * W2);
  return x;
}

NonlinearSample NonlinearSystem::sample(const State& x, double t) const {
  const Kinematics k = kinematics(x);
  NonlinearSample s;
  s.t_s = t;
  s.nose_axis = k.R2.col(0);
  s.body1_axis = k.R1.col(0);
  const Vector3d& e = s.nose_axis;
  s.pitch_rad = -std::asin(std::clamp(e.z(), -1.0, 1.0));
  s.yaw_rad = std::atan2(e.y(), e.x());
  s.omega1_rad_s = k.R1 * k.w1;
  s.omega2_rad_s = k.R2 * k.w2;
  const double m = m1_ + m2_;
  const Vector3d xC = (m1_ * k.x1 + m2_ * k.x2) / m;
  const Vector3d vC = (m1_ * k.v1 + m2_ * k.v2) / m;
  s.angular_momentum_N_m_s = k.R1 * (J1_ * k.w1) + k.R2 * (J2_ * k.w2) +
                             m1_ * (k.x1 - xC).cross(k.v1 - vC) + m2_ * (k.x2 - xC).cross(k.v2 - vC);
  s.theta_rad = rotation_vector(k.qrel);
  s.energy_J = 0.5 * (m1_ * k.v1.squaredNorm() + m2_ * k.v2.squaredNorm() + k.w1.dot(J1_ * k.w1) +
                      k.w2.dot(J2_ * k.w2) + k_ * s.theta_rad.squaredNorm());
  s.joint_gap_m = (k.x1 + k.R1 * a1_R_ - k.x2 - k.R2 * a2_R_).norm();
  s.twist_residual = k.qrel.w() < 0 ? -k.qrel.x() : k.qrel.x();
  return s;
}

std::vector<State> integrate(const NonlinearSystem& system, State& x, double t0,
                             std::span<const double> times, const NonlinearOptions& options) {
  namespace odeint = boost::numeric::odeint;
  std::vector<State> out;
  if (times.empty()) return out;
  std::vector<double> grid;
  grid.reserve(times.size() + 1);
  grid.push_back(t0);
  grid.insert(grid.end(), times.begin(), times.end());
  const double direction = times.back() >= t0 ? 1.0 : -1.0;
  for (std::size_t i = 1; i < grid.size(); ++i) {
    if (!std::isfinite(grid[i]) || direction * (grid[i] - grid[i - 1]) < 0) {
      throw ModelError("nonlinear simulation: sample times must be finite and monotonic away from the start");
    }
  }
  if (!(options.rel_tol > 0) || !(options.abs_tol >= 0)) {
    throw ModelError("nonlinear simulation: tolerances must be positive");
  }
  out.reserve(times.size());
  // The integrator works on a std::vector copy of the state (a stepper over std::array trips
  // GCC's -Wmaybe-uninitialized inside Boost.Odeint when it is copied).
  using Vec = std::vector<double>;
  auto to_state = [](const Vec& v) {
    State s;
    std::copy(v.begin(), v.end(), s.begin());
    return s;
  };
  auto stepper = odeint::make_controlled(options.abs_tol, options.rel_tol, odeint::runge_kutta_fehlberg78<Vec>());
  auto sys = [&system, &to_state](const Vec& v, Vec& dvdt, double t) {
    State d;
    system(to_state(v), d, t);
    std::copy(d.begin(), d.end(), dvdt.begin());
  };
  bool first = true;
  auto observer = [&](const Vec& v, double) {
    if (first) {
      first = false;
      return;
    }
    out.push_back(to_state(v));
  };
  Vec xv(x.begin(), x.end());
  try {
    odeint::integrate_times(stepper, sys, xv, grid.begin(), grid.end(), direction * 1e-5, observer);
  } catch (const std::overflow_error& e) {
    throw ModelError(fmt::format("nonlinear simulation: integration failed: {}", e.what()));
  }
  x = to_state(xv);
  return out;
}

}  // namespace nonlinear

Eigen::Vector2d transverse_rate_mrad_s(const NonlinearSample& sample, double I_T_kg_m2) {
  const Eigen::Vector3d& x1 = sample.body1_axis;
  const Eigen::Vector3d& h = sample.angular_momentum_N_m_s;
  const Eigen::Vector3d h_perp = h - h.dot(x1) * x1;
  return 1e3 * Eigen::Vector2d(h_perp.y(), h_perp.z()) / I_T_kg_m2;
}

std::vector<NonlinearSample> simulate_nonlinear(const Rocket& rocket, const Params& p,
                                                std::span<const double> t_s, const NonlinearOptions& options) {
  for (std::size_t i = 0; i < t_s.size(); ++i) {
    if (!std::isfinite(t_s[i]) || t_s[i] < 0 || (i > 0 && t_s[i] < t_s[i - 1])) {
      throw ModelError("simulate_nonlinear: sample times must be finite, >= 0 and sorted");
    }
  }
  const nonlinear::NonlinearSystem system(rocket, p, options);
  nonlinear::State x = system.eog_state();
  const std::vector<nonlinear::State> states = nonlinear::integrate(system, x, 0.0, t_s, options);
  std::vector<NonlinearSample> out;
  out.reserve(states.size());
  for (std::size_t i = 0; i < states.size(); ++i) out.push_back(system.sample(states[i], t_s[i]));
  return out;
}

}  // namespace lever
