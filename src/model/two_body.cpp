// Linearized two-body model: the matrices of Eq. (1) and its closed-form solution.
// Every element is derived in docs/two-body-model.md; section numbers (§) refer to it.
#include "lever/model/two_body.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/model/rocket_fingerprint.hpp"
#include "lever/recent_cache.hpp"

namespace lever {

using Complex = std::complex<double>;
namespace {
constexpr Complex kI{0.0, 1.0};

// phi1(z, t) = (e^{z t} - 1) / z = integral_0^t e^{z tau} d tau, stable for small |z t|.
Complex phi1(Complex z, double t, Complex ezt) {
  const Complex zt = z * t;
  if (std::abs(zt) < 1e-4) return t * (1.0 + zt * (0.5 + zt * (1.0 / 6.0 + zt / 24.0)));
  return (ezt - 1.0) / z;
}

// Complex product of finite numbers: the textbook formula, without the C99 Annex G recovery
// of infinities that std::complex's operator* checks for on every product.
inline Complex mul(Complex a, Complex b) {
  return {a.real() * b.real() - a.imag() * b.imag(), a.real() * b.imag() + a.imag() * b.real()};
}

// phi1 with |z| and 1/z given (the influence functions' inner loop: a product is several times
// cheaper than a complex division, and differs from it by an ulp; |z t| = |z| |t|).
Complex phi1_reciprocal(Complex z, double abs_z, Complex inv_z, double t, Complex ezt) {
  if (abs_z * std::abs(t) < 1e-4) {
    const Complex zt = z * t;
    return t * (1.0 + zt * (0.5 + zt * (1.0 / 6.0 + zt / 24.0)));
  }
  return mul(ezt - 1.0, inv_z);
}

// A complex coefficient a + ib acting on the complex variable v2 + i v3 becomes the real
// 2x2 block [[a, -b], [b, a]] on (v2, v3) (§3, "from complex to real form").
void put_block(Matrix6& m, int row, int col, Complex coefficient) {
  m(row, col) = coefficient.real();
  m(row, col + 1) = -coefficient.imag();
  m(row + 1, col) = coefficient.imag();
  m(row + 1, col + 1) = coefficient.real();
}

// Share of a 6-vector in the "positive whirl" combination (v1 + i v2, v3 + i v4, v5 + i v6):
// an eigenvector of the complex (3x3) form has it, its real-form conjugate has none.
double positive_whirl_share(const Eigen::Matrix<Complex, 6, 1>& v) {
  double plus = 0.0, minus = 0.0;
  for (int p = 0; p < 3; ++p) {
    plus += std::norm(v(2 * p) + kI * v(2 * p + 1));
    minus += std::norm(v(2 * p) - kI * v(2 * p + 1));
  }
  return plus / (plus + minus);
}
}  // namespace

const std::array<std::string, kNumParams>& param_names() {
  static const std::array<std::string, kNumParams> names = {
      "theta_n0", "psi_n0", "theta_rate_n0", "psi_rate_n0", "alpha_y", "alpha_z"};
  return names;
}

LinearMatrices linear_matrices(const Rocket& rocket, ThrustModel thrust) {
  const DerivedQuantities q = derive(rocket);
  const double A2 = rocket.body2.axial_inertia_kg_m2;
  const double J2 = rocket.body2.transverse_inertia_kg_m2;
  const double r2 = rocket.body2.r_m;
  const double L = rocket.body1.l_m + r2;  // C1 -> C2
  const double s = q.sigma_kg;
  const double mu2 = rocket.body2.mass_kg / q.m_kg;  // m2 / m: body 2's share of the thrust
  const double W = rocket.spin_rate_rad_s;           // Omega_1
  const double W2 = W * W;
  const double FT = rocket.thrust_N;
  const double k = rocket.stiffness_N_m_per_rad;
  const double c = rocket.damping_N_m_s_per_rad;
  const double IT = q.I_T_kg_m2;
  const double IA = q.I_A_kg_m2;

  // Complex form (§3), rows: (A) whole rocket about C, (B) body 2 about C2 with the joint
  // force eliminated through the relative acceleration of C2 w.r.t. C1, (C) kinematics.
  // Variables: w = Omega2 + i Omega3, u = omega2 + i omega3, h = theta2 + i theta3.
  const double body2_coupling = J2 + s * r2 * L;  // d H_C / d u  (Eq. A5)
  const Complex M[3][3] = {{IT, body2_coupling, 0.0},
                           {body2_coupling, J2 + s * r2 * r2, 0.0},
                           {0.0, 0.0, 1.0}};
  const Complex K[3][3] = {
      {-kI * (IT - IA) * W,                      // gyroscopic, rigid rocket (Eq. A6)
       -kI * (2.0 * J2 - A2 + 2.0 * s * r2 * L) * W,  // Coriolis of body 2's relative rate
       (J2 - A2 + s * r2 * L) * W2 + r2 * mu2 * FT},  // centrifugal + thrust on bent rocket
      {-kI * (J2 - A2 + s * r2 * L) * W,
       -kI * (2.0 * J2 - A2 + 2.0 * s * r2 * r2) * W - c,
       (J2 - A2 + s * r2 * r2) * W2 + r2 * mu2 * FT - k},
      {0.0, 1.0, 0.0}};
  // Forcing per unit alpha_hat = alpha_z - i alpha_y (thrust direction (1, alpha_z, -alpha_y)).
  const Complex F[3] = {-kI * FT * q.l_C_m,
                        thrust == ThrustModel::kForceAtP ? -kI * r2 * mu2 * FT : Complex{0.0},
                        0.0};

  LinearMatrices out;
  out.I.setZero();
  out.B.setZero();
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) {
      put_block(out.I, 2 * row, 2 * col, M[row][col]);
      put_block(out.B, 2 * row, 2 * col, K[row][col]);
    }
    // f alpha_hat = (a + ib)(alpha_z - i alpha_y): y-row b alpha_y + a alpha_z,
    // z-row -a alpha_y + b alpha_z.
    const double a = F[row].real(), b = F[row].imag();
    out.T_alpha(2 * row, 0) = b;
    out.T_alpha(2 * row, 1) = a;
    out.T_alpha(2 * row + 1, 0) = -a;
    out.T_alpha(2 * row + 1, 1) = b;
  }
  return out;
}

EogState eog_state(const Rocket& rocket, const Params& p) {
  const DerivedQuantities q = derive(rocket);
  const double W = rocket.spin_rate_rad_s;
  const double k1 = q.k1, k2 = q.k2;
  EogState e;
  e.x0(0) = -(k1 / k2) * p(kThetaRateN0);                    // Eq. (6a)
  e.x0(1) = -(k1 / k2) * p(kPsiRateN0);                      // Eq. (6b)
  e.x0(2) = k1 * (p(kThetaRateN0) + W * p(kPsiN0));          // Eq. (6c)
  e.x0(3) = k1 * (p(kPsiRateN0) - W * p(kThetaN0));          // Eq. (6d)
  e.x0(4) = k1 * p(kThetaN0);                                // Eq. (6e)
  e.x0(5) = k1 * p(kPsiN0);                                  // Eq. (6f)
  e.Theta0_rad = -e.x0(4) / k2;                              // Eq. (6g)
  e.Psi0_rad = -e.x0(5) / k2;                                // Eq. (6h)
  return e;
}

Eigen::Vector2d transverse_momentum_rate(const Rocket& rocket, const Vector6& x) {
  const DerivedQuantities q = derive(rocket);
  const double W = rocket.spin_rate_rad_s;
  const double A2 = rocket.body2.axial_inertia_kg_m2, J2 = rocket.body2.transverse_inertia_kg_m2;
  const double L = rocket.body1.l_m + rocket.body2.r_m;
  const double a = J2 + q.sigma_kg * rocket.body2.r_m * L;                  // row A's coupling, §3
  const double tilt = W * (J2 - A2 + q.sigma_kg * rocket.body2.r_m * L);  // body 2's axial momentum tilted by h, §4
  // H^ = I_T w + a u + i tilt h, written in (y, z) parts; i (h2 + i h3) = -h3 + i h2.
  const double Hy = q.I_T_kg_m2 * x(0) + a * x(2) - tilt * x(5);
  const double Hz = q.I_T_kg_m2 * x(1) + a * x(3) + tilt * x(4);
  return Eigen::Vector2d(Hy, Hz) / q.I_T_kg_m2;
}

Eigen::Matrix<double, 2, kNumParams> eog_transverse_rate_map(const Rocket& rocket) {
  Eigen::Matrix<double, 2, kNumParams> M;
  for (int j = 0; j < kNumParams; ++j) {
    Params unit = Params::Zero();
    unit(j) = 1.0;
    M.col(j) = transverse_momentum_rate(rocket, eog_state(rocket, unit).x0);
  }
  return M;
}

TwoBodyModel::TwoBodyModel(const Rocket& rocket, ThrustModel thrust)
    : rocket_(rocket), matrices_(linear_matrices(rocket, thrust)), spin_rad_s_(rocket.spin_rate_rad_s) {
  const Matrix6 A = matrices_.I.lu().solve(matrices_.B);
  Eigen::EigenSolver<Matrix6> solver(A);
  if (solver.info() != Eigen::Success) throw ModelError("eigen-decomposition of I^-1 B failed");
  s_ = solver.eigenvalues();
  V_ = solver.eigenvectors();
  const Eigen::PartialPivLU<Eigen::Matrix<Complex, 6, 6>> Vlu(V_);
  V_inv_ = Vlu.inverse();
  I_inv_ = matrices_.I.inverse();
  // A defective (non-diagonalizable) A would make V singular: refuse rather than mislead.
  const double rcond = 1.0 / (V_.cwiseAbs().rowwise().sum().maxCoeff() *
                              Vlu.inverse().cwiseAbs().rowwise().sum().maxCoeff());
  if (!(rcond > 1e-10)) throw ModelError("two-body system matrix is (nearly) defective");

  // The closed form divides by s_k and by s_k + i Omega1 (Eqs. T4-T5); both vanish only
  // for a rocket that does not spin, which is outside this model's purpose.
  for (int k = 0; k < 6; ++k) {
    if (std::abs(s_(k)) < 1e-6 || std::abs(s_(k) + kI * spin_rad_s_) < 1e-9)
      throw ModelError(fmt::format(
          "closed form is degenerate for rocket '{}' (mode {} at s = {:.3g}{:+.3g}i rad/s): "
          "the two-body closed form needs a spinning rocket",
          rocket.name, k, s_(k).real(), s_(k).imag()));
  }

  for (int j = 0; j < kNumParams; ++j) {
    const LinearInput in = parameter_input(j);
    eta0_.col(j) = V_inv_ * in.x0.cast<Complex>();
    g_.col(j) = V_inv_ * (I_inv_ * in.forcing).cast<Complex>();
    euler0_(j) = in.euler0;
  }

  for (int k = 0; k < 6; ++k) {
    inv_s_(k) = 1.0 / s_(k);
    z_(k) = s_(k) + kI * spin_rad_s_;
    inv_z_(k) = 1.0 / z_(k);
    abs_s_(k) = std::abs(s_(k));
    abs_z_(k) = std::abs(z_(k));
    rate_row_(k) = V_(0, k) + kI * V_(1, k);
    bend_row_(k) = V_(4, k) + kI * V_(5, k);
    conjugate_of_[static_cast<std::size_t>(k)] = -1;
    for (int m = 0; m < k; ++m) {
      if (s_(m) == std::conj(s_(k)) && s_(k).imag() != 0.0 && conjugate_of_[static_cast<std::size_t>(m)] < 0) {
        conjugate_of_[static_cast<std::size_t>(k)] = m;
        break;
      }
    }
  }

  parameter_sums_ = exponential_sums(eta0_, g_, euler0_);

  // The precession mode: of the positive-whirl modes, the one slowest from the ground.
  double best = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 6; ++k) {
    if (positive_whirl_share(V_.col(k)) < 0.5) continue;
    const double inertial = std::abs((s_(k) + kI * spin_rad_s_).imag());
    if (inertial < best) {
      best = inertial;
      precession_index_ = k;
    }
  }
}

std::vector<Mode> TwoBodyModel::modes() const {
  std::vector<Mode> out;
  for (int k = 0; k < 6; ++k) {
    if (positive_whirl_share(V_.col(k)) < 0.5) continue;
    Mode m;
    m.kind = (k == precession_index_) ? "precession" : "bending";
    m.eigenvalue = s_(k);
    m.body_frequency_hz = std::abs(s_(k).imag()) / (2.0 * std::numbers::pi);
    m.inertial_frequency_hz = std::abs((s_(k) + kI * spin_rad_s_).imag()) / (2.0 * std::numbers::pi);
    m.damping_ratio = -s_(k).real() / std::abs(s_(k));
    out.push_back(m);
  }
  std::sort(out.begin(), out.end(), [](const Mode& a, const Mode& b) {
    if ((a.kind == "precession") != (b.kind == "precession")) return a.kind == "precession";
    return a.inertial_frequency_hz < b.inertial_frequency_hz;
  });
  return out;
}

double TwoBodyModel::precession_share() const {
  // omega' is the precession mode's share of w = Omega2 + i Omega3 at EOG for a unit nose
  // pitch rate (§5): the other modes are the bending vibration that averages out.
  Params unit = Params::Zero();
  unit(kThetaRateN0) = 1.0;
  return std::abs(precession_rate_at_eog(unit));
}

std::complex<double> TwoBodyModel::precession_rate_at_eog(const Params& p) const {
  const int k = precession_index_;
  return (V_(0, k) + kI * V_(1, k)) * (eta0_.row(k) * p.cast<Complex>())(0);
}

double TwoBodyModel::momentum_c_factor() const { return eog_transverse_rate_map(rocket_)(0, kThetaRateN0); }

double TwoBodyModel::c_factor_paper_formula() const {
  // The seed paper's printed formula with its GEM 8 reading B1 = A2, B2 = J2 (§5).
  const DerivedQuantities q = derive(rocket_);
  const double B1 = rocket_.body2.axial_inertia_kg_m2;
  const double B2 = rocket_.body2.transverse_inertia_kg_m2;
  const double sigma_term = q.sigma_kg * rocket_.body2.r_m * (rocket_.body1.l_m + rocket_.body1.r_m);
  return (B2 - B1 + sigma_term) / (q.I_T_kg_m2 - q.I_A_kg_m2) * q.k1 - q.k1 / q.k2;
}

void TwoBodyModel::evaluate(const Params& p, double t, Vector6* x, Complex* euler) const {
  const Eigen::Matrix<Complex, 6, 1> eta0 = eta0_ * p.cast<Complex>();
  const Eigen::Matrix<Complex, 6, 1> g = g_ * p.cast<Complex>();
  const Complex spin_i = kI * spin_rad_s_;
  const Complex e_spin = std::exp(spin_i * t);
  const Complex q0 = phi1(spin_i, t, e_spin);
  Eigen::Matrix<Complex, 6, 1> eta;
  Complex sum_euler = (euler0_ * p.cast<Complex>())(0);
  for (int k = 0; k < 6; ++k) {
    const Complex e_s = std::exp(s_(k) * t);
    eta(k) = e_s * eta0(k) + phi1(s_(k), t, e_s) * g(k);  // Eq. (T2)
    const Complex z = s_(k) + spin_i;
    const Complex qk = phi1(z, t, std::exp(z * t));
    // Theta + i Psi = integral of e^{i Phi} (Omega2 + i Omega3): Eqs. (4), (T4).
    sum_euler += (V_(0, k) + kI * V_(1, k)) * (eta0(k) * qk + g(k) * (qk - q0) / s_(k));
  }
  *x = (V_ * eta).real();
  *euler = sum_euler;
}

NoseAngles TwoBodyModel::nose_angles(const Params& p, double t_s) const {
  Eigen::Matrix<double, 1, 1> pitch, yaw;
  const Eigen::Matrix<Complex, 1, 1> euler0 = euler0_ * p.cast<Complex>();
  modal_influence(eta0_ * p.cast<Complex>(), g_ * p.cast<Complex>(), euler0, std::span(&t_s, 1), pitch, yaw);
  return {pitch(0, 0), yaw(0, 0)};
}

TwoBodyModel::State TwoBodyModel::state(const Params& p, double t_s) const {
  State st;
  Complex euler;
  evaluate(p, t_s, &st.x, &euler);
  st.Theta_rad = euler.real();
  st.Psi_rad = euler.imag();
  return st;
}

LinearInput TwoBodyModel::parameter_input(int j) const {
  LinearInput in;
  Params unit = Params::Zero();
  unit(j) = 1.0;
  if (j == kAlphaY || j == kAlphaZ) {
    in.forcing = matrices_.T_alpha.col(j - kAlphaY);
  } else {
    const EogState e = eog_state(rocket_, unit);
    in.x0 = e.x0;
    in.euler0 = Complex(e.Theta0_rad, e.Psi0_rad);
  }
  return in;
}

void TwoBodyModel::influence(std::span<const double> t_s, Eigen::Ref<Eigen::MatrixXd> pitch,
                             Eigen::Ref<Eigen::MatrixXd> yaw) const {
  // The sums of exponentials cost a third of the modal form per instant, but their terms are
  // up to 1/(|z| t) times the result (phi1's cancellation, which the modal form avoids by its
  // series for small |z t|): used when that factor is below 1e3 over the instants asked for,
  // i.e. the rounding stays below ~1e-13 of the largest value (docs/fitting.md §1).
  double t_max = 0.0;
  for (const double t : t_s) t_max = std::max(t_max, std::abs(t));
  if (parameter_sums_.min_rate * t_max >= 1e-3) {
    sum_exponentials(parameter_sums_, t_s, pitch, yaw);
  } else {
    modal_influence(eta0_, g_, euler0_, t_s, pitch, yaw);
  }
}

TwoBodyModel::ExponentialSums TwoBodyModel::exponential_sums(
    const ModalColumns& eta0, const ModalColumns& g, const Eigen::Matrix<Complex, 1, Eigen::Dynamic>& euler0) const {
  // Eqs. (T2), (T4), (T5) with phi1 written out and G = g / s_k (docs/fitting.md §1):
  //   N_c(t) = C_c + e^{i Omega1 t} [B_c + sum_k A_kc e^{s_k t}],
  //   A_kc = (eta0_kc + G_kc) (rate_k / z_k + bend_k),  B_c = -sum_k G_kc (rate_k / (i Omega1) + bend_k),
  //   C_c = euler0_c + sum_k [G_kc rate_k (1 / (i Omega1) - 1 / z_k) - eta0_kc rate_k / z_k].
  // A conjugate pair (k, m) has e^{s_m t} = conj(e^{s_k t}) = a - ib, so A_k e + A_m conj(e) =
  // (A_k + A_m) a + i (A_k - A_m) b: two complex-times-real products instead of two complex products.
  const Eigen::Index n = eta0.cols();
  const Complex inv_spin_i = 1.0 / (kI * spin_rad_s_);
  ExponentialSums out;
  out.P.setZero(6, n);
  out.Q.setZero(6, n);
  out.B.setZero(1, n);
  out.C = euler0;
  out.min_rate = std::numeric_limits<double>::infinity();
  std::array<int, 6> slot{};
  for (int k = 0; k < 6; ++k) {
    const int pair = conjugate_of_[static_cast<std::size_t>(k)];
    if (pair >= 0) {
      slot[static_cast<std::size_t>(k)] = slot[static_cast<std::size_t>(pair)];
    } else {
      slot[static_cast<std::size_t>(k)] = out.count;
      out.mode[static_cast<std::size_t>(out.count++)] = k;
    }
    out.min_rate = std::min({out.min_rate, abs_s_(k), abs_z_(k)});
  }
  for (int k = 0; k < 6; ++k) {
    const int m = slot[static_cast<std::size_t>(k)];
    const bool conjugate = conjugate_of_[static_cast<std::size_t>(k)] >= 0;  // e^{s_k t} = a - ib
    const Complex rate_z = rate_row_(k) * inv_z_(k);
    for (Eigen::Index c = 0; c < n; ++c) {
      const Complex G = g(k, c) * inv_s_(k);
      const Complex A = (eta0(k, c) + G) * (rate_z + bend_row_(k));
      out.P(m, c) += A;
      out.Q(m, c) += conjugate ? -kI * A : kI * A;
      out.B(c) -= G * (rate_row_(k) * inv_spin_i + bend_row_(k));
      out.C(c) += G * rate_row_(k) * (inv_spin_i - inv_z_(k)) - eta0(k, c) * rate_z;
    }
  }
  return out;
}

void TwoBodyModel::sum_exponentials(const ExponentialSums& sums, std::span<const double> t_s,
                                    Eigen::Ref<Eigen::MatrixXd> pitch, Eigen::Ref<Eigen::MatrixXd> yaw) const {
  const Eigen::Index n_inputs = sums.P.cols();
  std::array<double, 6> re{}, im{};  // e^{s_m t}
  for (std::size_t i = 0; i < t_s.size(); ++i) {
    const double t = t_s[i];
    for (int m = 0; m < sums.count; ++m) {
      const Complex s = s_(sums.mode[static_cast<std::size_t>(m)]);
      const double decay = std::exp(s.real() * t);
      re[static_cast<std::size_t>(m)] = decay * std::cos(s.imag() * t);
      im[static_cast<std::size_t>(m)] = decay * std::sin(s.imag() * t);
    }
    const Complex e_spin(std::cos(spin_rad_s_ * t), std::sin(spin_rad_s_ * t));
    const auto row = static_cast<Eigen::Index>(i);
    for (Eigen::Index c = 0; c < n_inputs; ++c) {
      Complex w = sums.B(c);
      for (int m = 0; m < sums.count; ++m) {
        w += sums.P(m, c) * re[static_cast<std::size_t>(m)] + sums.Q(m, c) * im[static_cast<std::size_t>(m)];
      }
      const Complex nose = sums.C(c) + mul(e_spin, w);
      pitch(row, c) = nose.real();
      yaw(row, c) = nose.imag();
    }
  }
}

void TwoBodyModel::influence(std::span<const LinearInput> inputs, std::span<const double> t_s,
                             Eigen::Ref<Eigen::MatrixXd> pitch, Eigen::Ref<Eigen::MatrixXd> yaw) const {
  const auto n = static_cast<Eigen::Index>(inputs.size());
  ModalColumns eta0(6, n), g(6, n);
  Eigen::Matrix<Complex, 1, Eigen::Dynamic> euler0(1, n);
  for (Eigen::Index c = 0; c < n; ++c) {
    const LinearInput& in = inputs[static_cast<std::size_t>(c)];
    eta0.col(c) = V_inv_ * in.x0.cast<Complex>();
    g.col(c) = V_inv_ * (I_inv_ * in.forcing).cast<Complex>();
    euler0(c) = in.euler0;
  }
  modal_influence(eta0, g, euler0, t_s, pitch, yaw);
}

void TwoBodyModel::modal_influence(const ModalColumns& eta0, const ModalColumns& g,
                                   const Eigen::Matrix<Complex, 1, Eigen::Dynamic>& euler0,
                                   std::span<const double> t_s, Eigen::Ref<Eigen::MatrixXd> pitch,
                                   Eigen::Ref<Eigen::MatrixXd> yaw) const {
  // Per instant: the spin phasor e^{i Omega1 t} and the modal exponentials e^{s_k t} (three
  // complex exponentials for the three conjugate pairs), e^{z_k t} = e^{s_k t} e^{i Omega1 t},
  // then a 6-term sum per input (Eqs. T2, T4, T5). An input without initial amplitudes (the
  // misalignments) or without forcing (the EOG angles and rates) skips that half of the sum:
  // its terms are exact zeros.
  const Complex spin_i = kI * spin_rad_s_;
  const Complex inv_spin_i = 1.0 / spin_i;
  const double abs_spin = std::abs(spin_rad_s_);
  const Eigen::Index n_inputs = eta0.cols();
  // Which halves of the sum each input needs (the parameters: 6 inputs; others: few).
  constexpr Eigen::Index kFlags = 64;
  std::array<bool, kFlags> has_eta0{}, has_g{};
  for (Eigen::Index c = 0; c < n_inputs; ++c) {
    const bool a = !eta0.col(c).isZero(0.0), b = !g.col(c).isZero(0.0);
    if (c < kFlags) {
      has_eta0[static_cast<std::size_t>(c)] = a;
      has_g[static_cast<std::size_t>(c)] = b;
    }
  }
  const auto needs = [&](const std::array<bool, kFlags>& flags, Eigen::Index c) {
    return c >= kFlags || flags[static_cast<std::size_t>(c)];
  };
  std::array<Complex, 6> e_s{}, a_eta0{}, a_g{};  // e^{s_k t}; weights of eta0 and g in the nose angle
  for (std::size_t i = 0; i < t_s.size(); ++i) {
    const double t = t_s[i];
    const Complex e_spin = std::exp(spin_i * t);
    const Complex q0 = phi1_reciprocal(spin_i, abs_spin, inv_spin_i, t, e_spin);
    for (int k = 0; k < 6; ++k) {
      const auto ku = static_cast<std::size_t>(k);
      const int pair = conjugate_of_[ku];
      e_s[ku] = pair >= 0 ? std::conj(e_s[static_cast<std::size_t>(pair)]) : std::exp(s_(k) * t);
      const Complex p1 = phi1_reciprocal(s_(k), abs_s_(k), inv_s_(k), t, e_s[ku]);
      const Complex e_z = mul(e_s[ku], e_spin);
      const Complex qk = phi1_reciprocal(z_(k), abs_z_(k), inv_z_(k), t, e_z);
      a_eta0[ku] = mul(rate_row_(k), qk) + mul(bend_row_(k), e_z);
      a_g[ku] = mul(mul(rate_row_(k), qk - q0), inv_s_(k)) + mul(mul(e_spin, bend_row_(k)), p1);
    }
    const auto row = static_cast<Eigen::Index>(i);
    for (Eigen::Index c = 0; c < n_inputs; ++c) {
      Complex n = euler0(c);
      if (needs(has_eta0, c)) {
        for (int k = 0; k < 6; ++k) n += mul(a_eta0[static_cast<std::size_t>(k)], eta0(k, c));
      }
      if (needs(has_g, c)) {
        for (int k = 0; k < 6; ++k) n += mul(a_g[static_cast<std::size_t>(k)], g(k, c));
      }
      pitch(row, c) = n.real();
      yaw(row, c) = n.imag();
    }
  }
}

std::shared_ptr<const TwoBodyModel> shared_two_body_model(const Rocket& rocket) {
  static RecentCache<std::uint64_t, std::shared_ptr<const TwoBodyModel>, 4> recent;
  const std::uint64_t fingerprint = rocket_fingerprint(rocket);
  if (auto kept = recent.find(fingerprint)) return *kept;
  auto model = std::make_shared<const TwoBodyModel>(rocket);
  recent.remember(fingerprint, model);
  return model;
}

}  // namespace lever
