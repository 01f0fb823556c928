#pragma once
// Linearized two-body model of a spinning, thrusting, flexible rocket (seed paper,
// Eqs. (1)-(6)); derivation with every matrix element in docs/two-body-model.md.
//
// State x = (Omega2, Omega3, omega2, omega3, theta2, theta3)^T in body-1 axes:
//   Omega2,3  transverse angular velocity of body 1 (= of the Cxyz frame),
//   omega2,3  transverse angular velocity of body 2 relative to body 1 (= dtheta/dt),
//   theta2,3  small relative rotation of body 2 about y1, z1.
// Spin Omega1 is constant (T_A = 0 in Eq. (2)). Time t is measured from t_EOG.

#include <array>
#include <complex>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "lever/model/rocket.hpp"

namespace lever {

using Vector6 = Eigen::Matrix<double, 6, 1>;
using Matrix6 = Eigen::Matrix<double, 6, 6>;

/// The six fitted parameters, in this order, SI units (rad, rad/s).
enum Param : int {
  kThetaN0 = 0,      ///< Theta_n0, nose pitch at EOG
  kPsiN0 = 1,        ///< Psi_n0, nose yaw at EOG
  kThetaRateN0 = 2,  ///< dTheta_n0/dt
  kPsiRateN0 = 3,    ///< dPsi_n0/dt
  kAlphaY = 4,       ///< alpha_y, thrust misalignment (rotation about y1)
  kAlphaZ = 5,       ///< alpha_z, thrust misalignment (rotation about z1)
};
inline constexpr int kNumParams = 6;
using Params = Eigen::Matrix<double, kNumParams, 1>;

/// Canonical parameter names (also used by --fix and the JSON report).
const std::array<std::string, kNumParams>& param_names();

/// How thrust misalignment enters T of Eq. (1).
enum class ThrustModel {
  kForceAtP,    ///< the thrust is a force at P (formats.md section 3): default
  kPureCouple,  ///< the paper's Eq. (3) as printed: a couple F_T l_C alpha, rigid rows only
};

/// I, B and T of Eq. (1):  I dx/dt = B x + T,  T = T_alpha (alpha_y, alpha_z)^T.
struct LinearMatrices {
  Matrix6 I;
  Matrix6 B;
  Eigen::Matrix<double, 6, 2> T_alpha;
};

LinearMatrices linear_matrices(const Rocket& rocket, ThrustModel thrust = ThrustModel::kForceAtP);

/// Eq. (6): the EOG state x0 and the Euler angles (Theta_0, Psi_0) of body 1 from the nose
/// angles and rates in p (misalignment entries of p are ignored).
struct EogState {
  Vector6 x0;
  double Theta0_rad;
  double Psi0_rad;
};
EogState eog_state(const Rocket& rocket, const Params& p);

/// The transverse angular momentum of the whole rocket about its mass centre, normal to body
/// 1's axis, over I_T, for a state x of Eq. (1): H^ / I_T with H^ = I_T w + a u + i Omega1
/// (J2 - A2 + sigma r2 L) h (docs/two-body-model.md §4, §7). Returned as (pitch, yaw) rates:
/// at EOG (Phi = 0) body 1's y and z axes are the ground's, so these are the rates about Y
/// and Z (rad/s for x in SI; mrad/s for x in mrad, mrad/s).
Eigen::Vector2d transverse_momentum_rate(const Rocket& rocket, const Vector6& x);

/// The same at EOG as a linear map of the six parameters through Eq. (6): rate = M p. The
/// misalignment columns are zero (its torque acts only after EOG); M(0, kThetaRateN0) is the
/// momentum form of C (TwoBodyModel::momentum_c_factor).
Eigen::Matrix<double, 2, kNumParams> eog_transverse_rate_map(const Rocket& rocket);

/// Nose angles of Eq. (5).
struct NoseAngles {
  double pitch_rad;  ///< Theta_n
  double yaw_rad;    ///< Psi_n
};

/// One eigenmode of I^-1 B (complex modes; one of each conjugate pair is reported).
struct Mode {
  std::string kind;                 ///< "precession" (rigid body) or "bending"
  std::complex<double> eigenvalue;  ///< s in body-1 (spinning) axes, rad/s
  double body_frequency_hz;         ///< |Im s| / 2 pi, seen in body-1 axes
  double inertial_frequency_hz;     ///< |Im s + Omega1| / 2 pi, seen from the ground
  double damping_ratio;             ///< -Re s / |s| (body axes)
};

/// A linear input of Eq. (1): an initial state x0, initial Euler angles of body 1
/// (Theta0 + i Psi0) and a constant forcing f added to T (I dx/dt = B x + T + f). Each of the
/// six parameters is such an input; the model extensions of the discrepancy workflow add more.
struct LinearInput {
  Vector6 x0 = Vector6::Zero();
  std::complex<double> euler0 = 0.0;
  Vector6 forcing = Vector6::Zero();
};

/// Closed-form solution of Eqs. (1), (4), (5) for constant spin. Immutable after
/// construction; safe to share between threads.
class TwoBodyModel {
 public:
  explicit TwoBodyModel(const Rocket& rocket, ThrustModel thrust = ThrustModel::kForceAtP);

  const Rocket& rocket() const { return rocket_; }
  const LinearMatrices& matrices() const { return matrices_; }

  /// The three distinct modes: precession first, then the bending modes by frequency.
  std::vector<Mode> modes() const;

  /// The precession mode's share: the mean (vibration-averaged) transverse angular rate of the
  /// rocket while the bending lasts, per unit nose rate at EOG, exactly from the precession
  /// mode's share of the Eq. (6) state (0.27598 for GEM 8). Not the factor C the reports apply
  /// and print: that is momentum_c_factor() (docs/two-body-model.md §7).
  double precession_share() const;

  /// The precession mode's transverse angular velocity of body 1 at EOG, Omega2 + i Omega3,
  /// for the EOG state of p (angles and rates; misalignment has no share at t = 0). Its
  /// magnitude stays constant after EOG while its direction turns slowly at I_A Omega1 / I_T:
  /// this is the mallaunch rate with the bending vibration averaged out.
  std::complex<double> precession_rate_at_eog(const Params& p) const;

  /// Same ratio from the paper's printed formula, for comparison in docs and reports.
  double c_factor_paper_formula() const;

  /// C from the angular momentum at EOG, H^ / I_T per unit nose rate (k1 (J2 + sigma r2 L) /
  /// I_T - k1 / k2): the rate the rocket keeps once internal damping has handed the bending
  /// modes' share of the momentum back to the rigid body (docs/two-body-model.md §7). 0.25%
  /// below precession_share() for the GEM rockets. The reports' C.
  double momentum_c_factor() const;

  /// Influence functions: pitch(i, j) = d Theta_n(t_i) / d p_j, yaw likewise, t_i in s
  /// after EOG. The matrices must be t.size() x 6.
  void influence(std::span<const double> t_s, Eigen::Ref<Eigen::MatrixXd> pitch,
                 Eigen::Ref<Eigen::MatrixXd> yaw) const;

  /// Nose responses to arbitrary linear inputs: pitch(i, c), yaw(i, c) for input c at t_s[i]
  /// (matrices t_s.size() x inputs.size()).
  void influence(std::span<const LinearInput> inputs, std::span<const double> t_s,
                 Eigen::Ref<Eigen::MatrixXd> pitch, Eigen::Ref<Eigen::MatrixXd> yaw) const;

  /// The linear input of a unit value of parameter j.
  LinearInput parameter_input(int j) const;

  /// Nose angles for the parameter set p at time t_s after EOG.
  NoseAngles nose_angles(const Params& p, double t_s) const;

  /// Full state at time t_s: x(t), Theta(t), Psi(t).
  struct State {
    Vector6 x;
    double Theta_rad;
    double Psi_rad;
  };
  State state(const Params& p, double t_s) const;

 private:
  // State x(t) and Theta + i Psi of body 1 (Eqs. T2, T4).
  void evaluate(const Params& p, double t_s, Vector6* x, std::complex<double>* euler) const;
  using ModalColumns = Eigen::Matrix<std::complex<double>, 6, Eigen::Dynamic>;
  void modal_influence(const ModalColumns& eta0, const ModalColumns& g,
                       const Eigen::Matrix<std::complex<double>, 1, Eigen::Dynamic>& euler0,
                       std::span<const double> t_s, Eigen::Ref<Eigen::MatrixXd> pitch,
                       Eigen::Ref<Eigen::MatrixXd> yaw) const;

  // The nose angles of inputs as sums of exponentials (docs/fitting.md §1, "Influence
  // functions"): N_c(t) = C_c + e^{i Omega1 t} (B_c + sum_m (P_mc Re e^{s_m t} + Q_mc Im e^{s_m t}))
  // over the distinct exponentials m (a conjugate pair of modes shares one).
  struct ExponentialSums {
    std::array<int, 6> mode{};  // mode k of exponential m (its conjugate partner folded in)
    int count = 0;
    Eigen::Matrix<std::complex<double>, 6, Eigen::Dynamic> P, Q;
    Eigen::Matrix<std::complex<double>, 1, Eigen::Dynamic> B, C;
    double min_rate = 0.0;  // min_k min(|s_k|, |z_k|), rad/s: the cancellation test
  };
  ExponentialSums exponential_sums(const ModalColumns& eta0, const ModalColumns& g,
                                   const Eigen::Matrix<std::complex<double>, 1, Eigen::Dynamic>& euler0) const;
  void sum_exponentials(const ExponentialSums& sums, std::span<const double> t_s, Eigen::Ref<Eigen::MatrixXd> pitch,
                        Eigen::Ref<Eigen::MatrixXd> yaw) const;

  Rocket rocket_;
  LinearMatrices matrices_;
  double spin_rad_s_;
  Eigen::Matrix<std::complex<double>, 6, 1> s_;   // eigenvalues of A = I^-1 B
  Eigen::Matrix<std::complex<double>, 6, 6> V_;   // right eigenvectors (columns)
  Eigen::Matrix<std::complex<double>, 6, 6> V_inv_;
  Matrix6 I_inv_;
  // Per parameter j: modal initial amplitudes eta0(:, j) and modal forcing g(:, j).
  Eigen::Matrix<std::complex<double>, 6, kNumParams> eta0_;
  Eigen::Matrix<std::complex<double>, 6, kNumParams> g_;
  Eigen::Matrix<std::complex<double>, 1, kNumParams> euler0_;  // Theta0 + i Psi0
  int precession_index_ = 0;
  // Per mode, for the influence functions' inner loop (constant, so computed once): the
  // moduli and reciprocals of s_k and z_k = s_k + i Omega1 (a product instead of a complex division per
  // instant), the rows (V1 + i V2)_k and (V5 + i V6)_k of the nose angle, and the index of an
  // earlier mode whose eigenvalue is exactly conj(s_k) (-1 if none): e^{s_k t} is then the
  // conjugate of that mode's, one complex exponential saved per pair.
  Eigen::Matrix<std::complex<double>, 6, 1> inv_s_, z_, inv_z_, rate_row_, bend_row_;
  Eigen::Matrix<double, 6, 1> abs_s_, abs_z_;  // |s_k|, |z_k|: phi1's small-argument test
  std::array<int, 6> conjugate_of_{};
  ExponentialSums parameter_sums_;  // of the six parameters' inputs
};

/// The model of `rocket` (force at P), built once per process for the last few rockets seen
/// and shared after: a diagnosis scores some forty candidate models of one rocket, each with
/// the same nominal two-body model (its modes cost about a quarter of a fit). Keyed by
/// rocket_fingerprint. Throws ModelError as the constructor does; a failure is not kept.
std::shared_ptr<const TwoBodyModel> shared_two_body_model(const Rocket& rocket);

}  // namespace lever
