#pragma once
// Full nonlinear simulation of the two-body rocket (seed paper, Fig. 1) in maximal
// coordinates: each body is a free rigid body (position of C_j, velocity, attitude
// quaternion, angular velocity); the joint at R is enforced by constraint forces solved at
// every right-hand-side evaluation. It is an independent formulation of the physics of the
// linear model (two_body.hpp), used to make and check simulated optical-lever data. The
// equations and their derivation are in docs/nonlinear-sim.md.
//
// Frames: OXYZ is earth-fixed (X along the launcher); body j's axes C_j x_j y_j z_j with x_j the
// body's longitudinal axis. Quaternions are Hamilton, (w, x, y, z), and rotate body-j vectors
// into OXYZ. Geometry along x_j (rocket.hpp):
//   body 1: P at -r1 e1 from C1, R at +l1 e1;   body 2: R at -r2 e1 from C2, Q at +l2 e1.
// Joint at R: the two R points coincide, and the relative rotation q_rel = q1^* (x) q2 has no
// x1 component (no relative twist): it is the transverse rotation theta = (0, theta2, theta3).

#include <array>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"  // Params (Theta_n0, Psi_n0, dTheta_n0, dPsi_n0, alpha_y, alpha_z)

namespace lever {

/// Options of the nonlinear simulation. Defaults reproduce the shipped data's physics
/// (datasets/gem8/README.md). New physics ("hidden effects") is to be added here, each with a
/// neutral default; the places that consume them are marked in src/nonlinear_sim.cpp.
struct NonlinearOptions {
  double spin_torque_N_m = 0;  ///< T_A of Eq. (2): torque about x1 on body 1
  // Hidden effects (docs/diagnose.md); the neutral defaults give the shipped data's physics.
  /// Extra rigid-body rate of the whole rocket at EOG about OXYZ's Y and Z axes (launcher
  /// motion): added to both bodies after the Eq. (6)-like EOG state is built.
  Eigen::Vector2d launcher_rate_rad_s = Eigen::Vector2d::Zero();
  /// Tilt of body 2's principal axes from its geometric axes: rotation vector (0, y, z) in
  /// body-2 axes (dynamic imbalance, products of inertia).
  Eigen::Vector2d imbalance_rad = Eigen::Vector2d::Zero();
  /// Static aerodynamic moment K t^2 (e1 x X) on body 1 (restoring for K > 0): dynamic
  /// pressure ~ t^2 under constant thrust, angle of attack of body 1's axis e1 to the launch line.
  double aero_k_N_m_per_rad_s2 = 0;
  double rel_tol = 1e-11;      ///< relative tolerance of the Runge-Kutta-Fehlberg 7(8) control
  double abs_tol = 1e-13;      ///< absolute tolerance (state units: m, m/s, 1, rad/s)
};

/// One output sample. Vectors are in earth axes OXYZ unless said otherwise.
struct NonlinearSample {
  double t_s = 0;        ///< seconds after end-of-guidance
  double pitch_rad = 0;  ///< Theta_n = -asin(e_Z), e = nose (x2) axis in OXYZ
  double yaw_rad = 0;    ///< Psi_n = atan2(e_Y, e_X)
  Eigen::Vector3d nose_axis = Eigen::Vector3d::Zero();        ///< e = x2 axis
  Eigen::Vector3d body1_axis = Eigen::Vector3d::Zero();       ///< x1 axis
  Eigen::Vector3d omega1_rad_s = Eigen::Vector3d::Zero();     ///< body 1 (Omega), inertial axes
  Eigen::Vector3d omega2_rad_s = Eigen::Vector3d::Zero();     ///< body 2 (omega_2), inertial axes
  Eigen::Vector3d angular_momentum_N_m_s = Eigen::Vector3d::Zero();  ///< H about the mass centre C
  double energy_J = 0;   ///< kinetic energy of both bodies + spring energy k |theta|^2 / 2
  double joint_gap_m = 0;       ///< |R(body 1) - R(body 2)|, position constraint residual
  double twist_residual = 0;    ///< x component of q_rel's vector part (twist constraint)
  Eigen::Vector3d theta_rad = Eigen::Vector3d::Zero();  ///< rotation vector of q_rel, body-1 axes
};

/// The rate the rocket keeps as a rigid body once the bending has died out, (pitch, yaw) mrad/s:
/// H about the mass centre less its component along body 1's axis (the spin's momentum), over
/// I_T; OXYZ's Y and Z rates are the pitch and yaw rates (d Theta = omega_Y, d Psi = omega_Z).
/// Read at EOG it is the mallaunch rate H_perp / I_T (docs/diagnose.md §M).
Eigen::Vector2d transverse_rate_mrad_s(const NonlinearSample& sample, double I_T_kg_m2);

/// Simulate the free flight from end-of-guidance (t = 0) with the EOG state built from p
/// (nose angles and rates; alpha_y, alpha_z enter only the thrust direction) and return one
/// sample per entry of t_s (sorted, >= 0, seconds after EOG; repeats allowed).
/// Throws ModelError on invalid times or an integration failure.
std::vector<NonlinearSample> simulate_nonlinear(const Rocket& rocket, const Params& p,
                                                std::span<const double> t_s,
                                                const NonlinearOptions& options = {});

namespace nonlinear {

/// Integration state, 26 numbers: per body j (offset 13 (j-1)):
///   [0..2] position of C_j (OXYZ, m), [3..5] velocity of C_j (m/s),
///   [6..9] quaternion q_j = (w, x, y, z), body j -> OXYZ (kept unnormalised by the
///   integrator; only its direction is used), [10..12] omega_j in body-j axes (rad/s).
inline constexpr int kStateSize = 26;
using State = std::array<double, kStateSize>;
inline constexpr int kBody2 = 13;  ///< offset of body 2's block
inline constexpr int kPos = 0, kVel = 3, kQuat = 6, kOmega = 10;

/// Accelerations and joint loads solved from the Newton-Euler equations and the
/// acceleration-level constraints.
struct Accelerations {
  Eigen::Vector3d a1 = Eigen::Vector3d::Zero();       ///< d v_C1 / dt, OXYZ
  Eigen::Vector3d domega1 = Eigen::Vector3d::Zero();  ///< d omega_1 / dt, body-1 axes
  Eigen::Vector3d a2 = Eigen::Vector3d::Zero();
  Eigen::Vector3d domega2 = Eigen::Vector3d::Zero();  ///< body-2 axes
  Eigen::Vector3d joint_force_N = Eigen::Vector3d::Zero();  ///< on body 2 at R (OXYZ); -F on body 1
  double twist_torque_N_m = 0;  ///< lambda: torque lambda R_rel^T n on body 2, -lambda n on body 1
};

/// Constraint functions of a state: position level and velocity level.
struct Constraints {
  Eigen::Vector3d gap_m = Eigen::Vector3d::Zero();  ///< R(body 1) - R(body 2), OXYZ
  double twist = 0;                                 ///< v_x of q_rel (q normalised)
  Eigen::Vector3d gap_rate_m_s = Eigen::Vector3d::Zero();  ///< d gap / dt (velocity form)
  double twist_rate_form = 0;  ///< n . omega_r, equal to 2 d v_x / dt
};

/// The equations of motion of one rocket for one parameter set. Immutable after
/// construction; operator() is the Boost.Odeint system.
class NonlinearSystem {
 public:
  NonlinearSystem(const Rocket& rocket, const Params& p, const NonlinearOptions& options = {});

  /// The end-of-guidance state: P at the origin at rest, Q on the X axis with no transverse
  /// velocity, nose angles and rates from p, body-1 spin omega_1,x = Omega_1 and roll 0,
  /// both constraints satisfied at position and velocity level.
  State eog_state() const;

  /// dx/dt at time t (s after EOG).
  void operator()(const State& x, State& dxdt, double t) const;

  Accelerations accelerations(const State& x, double t) const;
  Constraints constraints(const State& x) const;

  /// Output quantities of a state (quaternions are normalised for the output only).
  NonlinearSample sample(const State& x, double t) const;

  /// Inertial velocity of the support points P (on body 1) and Q (on body 2).
  Eigen::Vector3d velocity_P(const State& x) const;
  Eigen::Vector3d velocity_Q(const State& x) const;
  /// Inertial positions of P and Q.
  Eigen::Vector3d position_P(const State& x) const;
  Eigen::Vector3d position_Q(const State& x) const;

  const Rocket& rocket() const { return rocket_; }

 private:
  struct Kinematics;
  Kinematics kinematics(const State& x) const;

  Rocket rocket_;
  Params p_;
  NonlinearOptions options_;
  // Mass properties about C_j in body-j axes (full matrices, so that a tilt of the principal
  // axes can be added later).
  double m1_, m2_;
  Eigen::Matrix3d J1_, J2_, J1_inv_, J2_inv_;
  Eigen::Vector3d a1_R_, a2_R_;  // C_j -> R in body-j axes: (l1,0,0), (-r2,0,0)
  Eigen::Vector3d a1_P_, a2_Q_;  // C1 -> P = (-r1,0,0), C2 -> Q = (l2,0,0)
  double k_, c_;                 // joint stiffness and damping
  Eigen::Vector3d thrust_body1_N_;  // F_T (1, alpha_z, -alpha_y)/|.| in body-1 axes
};

/// Integrate x (at time t0) with the controlled Runge-Kutta-Fehlberg 7(8) stepper through the
/// times (monotonic away from t0, either direction) and return the state at each of them.
/// x is left at the last time.
std::vector<State> integrate(const NonlinearSystem& system, State& x, double t0,
                             std::span<const double> times, const NonlinearOptions& options = {});

}  // namespace nonlinear
}  // namespace lever
