// The time-varying effects' integrators (docs/diagnose.md §2, §7 and §T): the reference RK4
// and the Taylor series with its kept solutions; the rest of ExtendedModel is in effects.cpp.
#include "lever/model/effects.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <memory>
#include <mutex>
#include <numeric>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "effects_cache.hpp"
#include "lever/errors.hpp"

namespace lever {


// The linear time-varying system of the time-varying effects (docs/diagnose.md §2, §7 and §T),
// shared by both integrators.
struct ExtendedModel::TimeVaryingSystem {
  Matrix6 A0, A1, A2, Ad;  // I^-1 B(Omega1) = A0 + Omega1 A1 + Omega1^2 A2, and the dOmega1/dt term
  Matrix6 I_inv;
  double spin0_rad_s = 0.0, spin_accel_rad_s2 = 0.0, aero_k = 0.0;
  Eigen::MatrixXd Y0;       // 8 x n: x (6), Theta, Psi at EOG, one column per linear input
  Eigen::MatrixXd F_const;  // 6 x n: I^-1 forcing at Omega1(0)
  Eigen::MatrixXd F_spin2;  // 6 x n: I^-1 forcing per unit Omega1^2 (the imbalance columns), else 0
  std::vector<bool> imbalance;  // columns whose forcing scales with Omega1^2
};

ExtendedModel::TimeVaryingSystem ExtendedModel::time_varying_system(const NonlinearValues& v) const {
  Rocket rocket = rocket_;
  rocket.stiffness_N_m_per_rad *= v.dyn.stiffness_factor;
  rocket.damping_N_m_s_per_rad *= v.dyn.damping_factor;
  TimeVaryingSystem sys;
  sys.spin0_rad_s = rocket.spin_rate_rad_s;
  sys.spin_accel_rad_s2 = v.dyn.spin_accel_rad_s2;
  sys.aero_k = v.dyn.aero_k;

  // B is a quadratic polynomial in Omega1 (docs/two-body-model.md §3), so three evaluations
  // give it exactly for any Omega1(t) = Omega1(0) + a t (§2 of docs/diagnose.md).
  Rocket r0 = rocket, r1 = rocket, rm = rocket;
  r0.spin_rate_rad_s = 0.0;
  r1.spin_rate_rad_s = 1.0;
  rm.spin_rate_rad_s = -1.0;
  const LinearMatrices m0 = linear_matrices(r0), m1 = linear_matrices(r1), mm = linear_matrices(rm);
  sys.I_inv = m0.I.inverse();
  sys.A0 = sys.I_inv * m0.B;
  sys.A1 = sys.I_inv * (0.5 * (m1.B - mm.B));
  sys.A2 = sys.I_inv * (0.5 * (m1.B + mm.B) - m0.B);
  // d Omega1/dt terms of the bent rocket's momentum (§2): row A -i a c3 h, row B -i a c4 h.
  const DerivedQuantities q = derive(rocket);
  const double J2 = rocket.body2.transverse_inertia_kg_m2, Ax2 = rocket.body2.axial_inertia_kg_m2;
  const double r2 = rocket.body2.r_m, L = rocket.body1.l_m + r2;
  const double c3 = J2 - Ax2 + q.sigma_kg * r2 * L, c4 = J2 - Ax2 + q.sigma_kg * r2 * r2;
  Matrix6 Bd = Matrix6::Zero();
  Bd(0, 5) = c3;
  Bd(1, 4) = -c3;
  Bd(2, 5) = c4;
  Bd(3, 4) = -c4;
  sys.Ad = sys.I_inv * Bd;

  const std::vector<LinearInput> inputs = state_inputs(*joint_model(v), sys.spin0_rad_s);
  const auto n = static_cast<Eigen::Index>(inputs.size());
  sys.Y0.resize(8, n);
  sys.F_const.resize(6, n);
  sys.F_spin2 = Eigen::MatrixXd::Zero(6, n);
  sys.imbalance.assign(static_cast<std::size_t>(n), false);
  for (Eigen::Index c = 0; c < n; ++c) {
    const LinearInput& in = inputs[static_cast<std::size_t>(c)];
    sys.Y0.block(0, c, 6, 1) = in.x0;
    sys.Y0(6, c) = in.euler0.real();
    sys.Y0(7, c) = in.euler0.imag();
    sys.F_const.col(c) = sys.I_inv * in.forcing;
  }
  // A forcing that grows as the spin squared (the imbalance's (J2 - A2) Omega1^2 eps, §6)
  // follows the spin as Omega1(t)^2: its columns' forcing at unit spin.
  Eigen::Index col = kNumParams;
  for (Effect e : effects_) {
    const EffectInfo& info = effect_info(e);
    if (info.role != ModelRole::kStateColumns) continue;
    const std::vector<LinearInput> unit_spin = info.state_inputs(rocket, 1.0);
    for (const LinearInput& in : unit_spin) {
      if (info.forcing_follows_spin) {
        sys.imbalance[static_cast<std::size_t>(col)] = true;
        sys.F_spin2.col(col) = sys.I_inv * in.forcing;
      }
      ++col;
    }
  }
  return sys;
}

void ExtendedModel::design_time_varying(const NonlinearValues& v, std::span<const double> t_s,
                                        Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) const {
  if (integrator_ == TimeVaryingIntegrator::kRk4Reference) {
    integrate_rk4(time_varying_system(v), t_s, pitch, yaw);
  } else {
    integrate_taylor(v, t_s, pitch, yaw);
  }
}

// The reference: fixed-step RK4 in ground axes, as the workflow used before the Taylor
// integrator (kept to prove the fast path equal, tests/test_effects.cpp). Over 80 lines on
// purpose: it is the frozen reference, one RK4 step written out as the old workflow ran it, and
// splitting it would change the code the Taylor path is proved equal to.
void ExtendedModel::integrate_rk4(const TimeVaryingSystem& sys, std::span<const double> t_s, Eigen::MatrixXd& pitch,
                                  Eigen::MatrixXd& yaw) {
  const double spin0 = sys.spin0_rad_s, spin_accel = sys.spin_accel_rad_s2, K = sys.aero_k;
  const Matrix6 &A0 = sys.A0, &A1 = sys.A1, &A2 = sys.A2, &Ad = sys.Ad;
  const Eigen::Index n = sys.Y0.cols();
  const Eigen::Matrix<double, 6, 2> I_inv_rowA = sys.I_inv.leftCols<2>();

  auto rhs = [&](double t, const Eigen::MatrixXd& Y, Eigen::MatrixXd& dY) {
    const double spin = spin0 + spin_accel * t;
    const double phi = spin0 * t + 0.5 * spin_accel * t * t;
    const Matrix6 A = A0 + spin * A1 + spin * spin * A2 + spin_accel * Ad;
    const double c = std::cos(phi), s = std::sin(phi);
    dY.resize(8, n);
    dY.topRows<6>().noalias() = A * Y.topRows<6>();
    for (Eigen::Index k = 0; k < n; ++k) {
      double scale = 1.0;
      if (sys.imbalance[static_cast<std::size_t>(k)]) scale = (spin * spin) / (spin0 * spin0);
      dY.block(0, k, 6, 1) += scale * sys.F_const.col(k);
    }
    if (K != 0.0) {
      // §7: aero moment on the rigid rocket, -K t^2 (Theta + i Psi) in ground axes, turned into
      // body-1 axes by e^{-i Phi}, acting in the rigid-body rows (row A).
      const double kt2 = -K * t * t;
      for (Eigen::Index k = 0; k < n; ++k) {
        const double ty = kt2 * Y(6, k), tz = kt2 * Y(7, k);  // ground-axes torque (Y, Z)
        const Eigen::Vector2d body(c * ty + s * tz, -s * ty + c * tz);
        dY.block(0, k, 6, 1) += I_inv_rowA * body;
      }
    }
    // Eq. (4) with Phi(t) = integral of Omega1.
    dY.row(6) = c * Y.row(0) - s * Y.row(1);
    dY.row(7) = s * Y.row(0) + c * Y.row(1);
  };

  auto nose_of = [&](double t, const Eigen::MatrixXd& Y, Eigen::Index row, Eigen::MatrixXd& P, Eigen::MatrixXd& Q) {
    const double phi = spin0 * t + 0.5 * spin_accel * t * t;
    const double c = std::cos(phi), s = std::sin(phi);
    P.row(row) = Y.row(6) + c * Y.row(4) - s * Y.row(5);  // Eq. (5a)
    Q.row(row) = Y.row(7) + s * Y.row(4) + c * Y.row(5);  // Eq. (5b)
  };

  const auto m = static_cast<Eigen::Index>(t_s.size());
  pitch.resize(m, n);
  yaw.resize(m, n);
  std::vector<std::size_t> order(t_s.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return t_s[a] < t_s[b]; });

  Eigen::MatrixXd k1, k2, k3, k4, tmp;
  auto advance = [&](Eigen::MatrixXd& Y, double& t, double t_target) {
    while (std::abs(t_target - t) > 1e-15) {
      const double remaining = t_target - t;
      const double steps = std::ceil(std::abs(remaining) / kTimeVaryingStep_s - 1e-9);
      const double h = remaining / std::max(1.0, steps);
      rhs(t, Y, k1);
      tmp = Y + 0.5 * h * k1;
      rhs(t + 0.5 * h, tmp, k2);
      tmp = Y + 0.5 * h * k2;
      rhs(t + 0.5 * h, tmp, k3);
      tmp = Y + h * k3;
      rhs(t + h, tmp, k4);
      Y += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
      t = (steps <= 1.0) ? t_target : t + h;
    }
  };
  // Forward from EOG for t >= 0; backward from EOG for samples before it (a clock offset).
  Eigen::MatrixXd Y = sys.Y0;
  double t = 0.0;
  for (std::size_t idx : order) {
    if (t_s[idx] < 0.0) continue;
    advance(Y, t, t_s[idx]);
    nose_of(t, Y, static_cast<Eigen::Index>(idx), pitch, yaw);
  }
  Y = sys.Y0;
  t = 0.0;
  for (auto it = order.rbegin(); it != order.rend(); ++it) {
    if (t_s[*it] >= 0.0) continue;
    advance(Y, t, t_s[*it]);
    nose_of(t, Y, static_cast<Eigen::Index>(*it), pitch, yaw);
  }
}

namespace {

using Matrix8 = Eigen::Matrix<double, 8, 8>;
using Vector8 = Eigen::Matrix<double, 8, 1>;
using Vector4 = Eigen::Matrix<double, 4, 1>;

// §T: the system in body-1 axes, Z = [x; e] with e = R(-Phi) (Theta, Psi), about t_c:
//   dZ/dt (t_c + s) = (M0 + s M1 + s^2 M2) Z + F0 + s F1 + s^2 F2   (exact: Omega1 is linear in t)
struct Expansion {
  Matrix8 M0 = Matrix8::Zero(), M1 = Matrix8::Zero(), M2 = Matrix8::Zero();
  Eigen::MatrixXd F0, F1, F2;  // 8 x columns
  bool m1_zero = true, m2_zero = true;
  Eigen::Vector2d e_turn0 = Eigen::Vector2d::Zero(), e_turn1 = Eigen::Vector2d::Zero();  // (M(6,7), M(7,6))
};

void expand_about(const Matrix6& A0, const Matrix6& A1, const Matrix6& A2, const Matrix6& Ad, const Matrix6& I_inv,
                  double spin0, double a, double K, const Eigen::MatrixXd& F_const, const Eigen::MatrixXd& F_spin2,
                  const std::vector<bool>& imbalance, double t_c, Expansion& e) {
  const double W = spin0 + a * t_c;  // Omega1(t_c)
  e.M0.topLeftCorner<6, 6>() = A0 + a * Ad + W * A1 + W * W * A2;
  e.M1.topLeftCorner<6, 6>() = a * A1 + 2.0 * a * W * A2;
  e.M2.topLeftCorner<6, 6>() = a * a * A2;
  // §7: the aero moment -K t^2 e acts in the rigid-body rows through I^-1.
  e.M0.block<6, 2>(0, 6) = -K * t_c * t_c * I_inv.leftCols<2>();
  e.M1.block<6, 2>(0, 6) = -2.0 * K * t_c * I_inv.leftCols<2>();
  e.M2.block<6, 2>(0, 6) = -K * I_inv.leftCols<2>();
  // de/dt = -Omega1 J e + (x_0, x_1): Eq. (4) seen from the spinning axes.
  e.M0(6, 0) = e.M0(7, 1) = 1.0;
  e.M0(6, 7) = W;
  e.M0(7, 6) = -W;
  e.M1(6, 7) = a;
  e.M1(7, 6) = -a;
  e.e_turn0 = {e.M0(6, 7), e.M0(7, 6)};
  e.e_turn1 = {e.M1(6, 7), e.M1(7, 6)};
  e.m1_zero = (a == 0.0 && K == 0.0);
  e.m2_zero = e.m1_zero;
  const Eigen::Index n = F_const.cols();
  e.F0.setZero(8, n);
  e.F1.setZero(8, n);
  e.F2.setZero(8, n);
  for (Eigen::Index c = 0; c < n; ++c) {
    if (imbalance[static_cast<std::size_t>(c)]) {
      e.F0.block(0, c, 6, 1) = W * W * F_spin2.col(c);
      e.F1.block(0, c, 6, 1) = 2.0 * a * W * F_spin2.col(c);
      e.F2.block(0, c, 6, 1) = a * a * F_spin2.col(c);
    } else {
      e.F0.block(0, c, 6, 1) = F_const.col(c);
    }
  }
}

// §T: an axisymmetric rocket's system commutes with the quarter turn about its axis (multiplying
// each complex pair by i), and the inputs come in (y, z) pairs whose second is the first turned
// by a quarter; then the second's response is the first's turned too. Checked, not assumed.
bool quarter_turn_pairs(const Matrix6& A0, const Matrix6& A1, const Matrix6& A2, const Matrix6& Ad,
                        const Matrix6& I_inv, const Eigen::MatrixXd& Y0, const Eigen::MatrixXd& F_const,
                        const Eigen::MatrixXd& F_spin2) {
  if (Y0.cols() % 2 != 0) return false;
  Matrix8 q = Matrix8::Zero();
  for (int p = 0; p < 4; ++p) {
    q(2 * p, 2 * p + 1) = -1.0;
    q(2 * p + 1, 2 * p) = 1.0;
  }
  const Matrix6 q6 = q.topLeftCorner<6, 6>();
  const Eigen::Matrix2d q2 = q.bottomRightCorner<2, 2>();
  auto near = [](const auto& a, const auto& b) { return (a - b).norm() <= 1e-12 * (a.norm() + b.norm()); };
  for (const Matrix6* A : {&A0, &A1, &A2, &Ad})
    if (!near(q6 * *A, *A * q6)) return false;
  const Eigen::Matrix<double, 6, 2> aero = I_inv.leftCols<2>();
  if (!near(q6 * aero, aero * q2)) return false;
  for (Eigen::Index j = 0; j < Y0.cols(); j += 2) {
    if (!near(Y0.col(j + 1), q * Y0.col(j))) return false;
    if (!near(F_const.col(j + 1), q6 * F_const.col(j))) return false;
    if (!near(F_spin2.col(j + 1), q6 * F_spin2.col(j))) return false;
  }
  return true;
}

// §T, "Block structure": the zeros of M that the two-body equations (docs/two-body-model.md §3)
// give every rocket: the bending-angle rows x_4, x_5 are dh/dt = (x_2, x_3), with no spin
// term; the Omega1^2 terms (A2) act on h only; the aero moment loads the rate rows only.
// Checked, not assumed: a system without these zeros takes the dense kernel.
bool block_structured(const Matrix6& A0, const Matrix6& A1, const Matrix6& A2, const Matrix6& Ad,
                      const Matrix6& I_inv) {
  Matrix6 a0 = A0;
  a0.block<2, 2>(4, 2).setZero();  // dh/dt = (x_2, x_3)
  const bool rows_h = a0.bottomRows<2>().isZero(0.0) && A1.bottomRows<2>().isZero(0.0) &&
                      A2.bottomRows<2>().isZero(0.0) && Ad.bottomRows<2>().isZero(0.0) &&
                      I_inv.block<2, 2>(4, 0).isZero(0.0);
  return rows_h && A2.topLeftCorner<4, 4>().isZero(0.0);
}

// One coefficient of the §T recurrence, (k + 1) c_{k+1} = M0 c_k + M1 c_{k-1} + M2 c_{k-2} + F_k
// before the division, by the nonzero blocks of M only (block_structured): the rate rows
// x_0..x_3 by 4 x 6 blocks (4 x 8 with an aero moment, whose columns are e), the bending-angle
// rows by dh/dt = (x_2, x_3), the e rows by Eq. (4), de/dt = (x_0, x_1) - Omega1 J e. 60
// multiply-adds instead of the dense 192; the terms are summed in the dense product's order,
// so the result is the same to the last bit (the skipped terms are exact zeros).
template <bool kAero>
Vector8 next_blocks(const Expansion& ex, const double* c0, const double* c1, const double* c2) {
  constexpr int kCols = kAero ? 8 : 6;
  const Eigen::Map<const Eigen::Matrix<double, kCols, 1>> x0(c0);
  Vector8 next;
  next.head<4>() = ex.M0.block<4, kCols>(0, 0).lazyProduct(x0);
  next.segment<2>(4) = ex.M0.block<2, 2>(4, 2).lazyProduct(Eigen::Map<const Eigen::Vector2d>(c0 + 2));
  // The e rows as one pair, (c0[0] + M0(6,7) c0[7], c0[1] + M0(7,6) c0[6]): written element by
  // element, the pair went to the stack as two halves and came back as one, a stalled load that
  // cost a quarter of the loop.
  using Pair = Eigen::Map<const Eigen::Vector2d>;
  next.segment<2>(6) = Pair(c0) + ex.e_turn0.cwiseProduct(Pair(c0 + 6).reverse());
  if (c1 != nullptr) {
    next.head<4>() += ex.M1.block<4, kCols>(0, 0).lazyProduct(Eigen::Map<const Eigen::Matrix<double, kCols, 1>>(c1));
    next.segment<2>(6) += ex.e_turn1.cwiseProduct(Pair(c1 + 6).reverse());
  }
  if (c2 != nullptr) {
    constexpr int kTail = kCols - 4;  // h (and e with an aero moment)
    next.head<4>() += ex.M2.block<4, kTail>(0, 4).lazyProduct(Eigen::Map<const Eigen::Matrix<double, kTail, 1>>(c2 + 4));
  }
  return next;
}

Vector8 next_dense(const Expansion& ex, const double* c0, const double* c1, const double* c2) {
  Vector8 next = ex.M0.lazyProduct(Eigen::Map<const Vector8>(c0));
  if (c1 != nullptr) next += ex.M1.lazyProduct(Eigen::Map<const Vector8>(c1));
  if (c2 != nullptr) next += ex.M2.lazyProduct(Eigen::Map<const Vector8>(c2));
  return next;
}

// Storage of dropped series, kept for the next on this thread (TaylorSolution::clear); bounded
// by a few models' worth.
constexpr std::size_t kBufferPoolLimit = 1024;
std::vector<std::vector<double>>& buffer_pool() {
  thread_local std::vector<std::vector<double>> pool;
  return pool;
}
std::vector<double> take_buffer() {
  auto& pool = buffer_pool();
  if (pool.empty()) return {};
  std::vector<double> b = std::move(pool.back());
  pool.pop_back();
  return b;
}
void give_buffer(std::vector<double>&& b) {
  auto& pool = buffer_pool();
  if (b.capacity() > 0 && pool.size() < kBufferPoolLimit) pool.push_back(std::move(b));
}

}  // namespace

// §T: the Taylor series of one set of dynamics (the key: the values that enter M and F), step
// by step from EOG forward and backward, as far as the instants asked for so far. Every instant
// inside a step is read off that step's series, so the same series serves every time map of
// the instants (clock offset §8, clock scale §9) and every instrument map (§10, §11).
struct ExtendedModel::TaylorSolution {
  double stiffness_factor = 1.0, damping_factor = 1.0, spin_accel = 0.0, aero_k = 0.0;
  TimeVaryingSystem sys;  // the columns integrated (one of each quarter-turn pair when `paired`)
  bool paired = false;
  bool blocks = false;  // M has the two-body zeros (block_structured): the sparse kernel
  Eigen::Index full_columns = 0;
  struct Step {
    double t_c = 0.0, h = 0.0;
    std::size_t terms = 0;
    std::vector<double> out;  // coefficient k of column j, rows x_4, x_5, e: out[(k n + j) 4 + r]
  };
  struct Branch {
    std::vector<Step> steps;  // in the direction of integration
    Eigen::MatrixXd Z;        // state at t_end
    double t_end = 0.0;
    double step_s = kTaylorStep_s;
  };
  Branch forward, backward;  // t >= 0 and t < 0
  std::vector<double> scratch = take_buffer();

  TaylorSolution() = default;
  TaylorSolution(const TaylorSolution&) = delete;
  TaylorSolution& operator=(const TaylorSolution&) = delete;
  ~TaylorSolution() {
    clear();
    give_buffer(std::move(scratch));
  }

  // Forget the series, keep the storage for the next (freeing and growing it again costs page
  // faults and heap trims: a diagnose drops a model with ~0.5 MB of series per candidate).
  void clear() {
    for (Branch* b : {&forward, &backward}) {
      for (Step& st : b->steps) give_buffer(std::move(st.out));
      b->steps.clear();
      b->t_end = 0.0;
      b->step_s = kTaylorStep_s;
    }
  }

  bool matches(const NonlinearValues& v) const {
    return v.dyn.stiffness_factor == stiffness_factor && v.dyn.damping_factor == damping_factor &&
           v.dyn.spin_accel_rad_s2 == spin_accel && v.dyn.aero_k == aero_k;
  }
  std::size_t series(double t_c, const Eigen::MatrixXd& Z, double h);
  void extend(Branch& b, double dir, double t_target);
  void read_off(std::span<const double> t_s, Eigen::MatrixXd& pitch, Eigen::MatrixXd& yaw) const;
};

namespace {

enum class Kernel { kDense, kBlocks, kBlocksAero };

// The §T recurrence of one step, for one kernel: the kernel is chosen once a step, not once a
// coefficient, so that the loop the compiler makes of it carries no dispatch (the dispatch
// inside the loop made its code, and its speed, depend on what else the translation unit held:
// docs/performance.md, "Diagnose after session 8").
template <Kernel kKernel>
std::size_t taylor_terms(const Expansion& ex, double* scratch, Eigen::Index n, double h, double start) {
  const auto columns = static_cast<std::size_t>(n);
  double largest = start, hk = 1.0;
  int quiet = 0;
  for (std::size_t k = 0; k < kTaylorMaxOrder; ++k) {
    const double k1 = static_cast<double>(k + 1);
    const bool with1 = !ex.m1_zero && k >= 1, with2 = !ex.m2_zero && k >= 2;
    const Eigen::MatrixXd* forcing = k == 0 ? &ex.F0 : k == 1 ? &ex.F1 : k == 2 ? &ex.F2 : nullptr;
    const double* c0 = scratch + k * columns * 8;
    double* c_next = scratch + (k + 1) * columns * 8;
    Vector8 biggest8 = Vector8::Zero();
    for (Eigen::Index j = 0; j < n; ++j) {
      // (k + 1) c_{k+1} = M0 c_k + M1 c_{k-1} + M2 c_{k-2} + F_k (§T), by fixed-size products
      // (unrolled: a general matrix-vector kernel costs twice as much here).
      const double* x0 = c0 + static_cast<std::size_t>(j) * 8;
      const double* x1 = with1 ? x0 - columns * 8 : nullptr;
      const double* x2 = with2 ? x0 - 2 * columns * 8 : nullptr;
      Vector8 next;
      if constexpr (kKernel == Kernel::kDense)
        next = next_dense(ex, x0, x1, x2);
      else
        next = next_blocks<kKernel == Kernel::kBlocksAero>(ex, x0, x1, x2);
      if (forcing != nullptr) next += forcing->col(j);
      next /= k1;
      Eigen::Map<Vector8>(c_next + static_cast<std::size_t>(j) * 8) = next;
      biggest8 = biggest8.cwiseMax(next.cwiseAbs());
    }
    hk *= std::abs(h);
    const double term = biggest8.maxCoeff() * hk;
    largest = std::max(largest, term);
    // Terms that grow far above the start would cancel in the sum and lose digits: the step
    // is too long for the rocket's fastest mode; the caller halves it.
    if (start > 0.0 && largest > 1e3 * start) return 0;
    // Two small terms in a row after the forcing has entered (k >= 2): the rest is rounding.
    quiet = (k >= 2 && term <= 1e-17 * largest) ? quiet + 1 : 0;
    if (quiet == 2) return k + 2;
  }
  return 0;
}

}  // namespace

// The Taylor coefficients c_k of one step (§T recurrence) into `scratch` (coefficient k of
// column j at scratch[(k n + j) 8]); returns the number of terms, or 0 when the step is too
// long for the rocket's fastest mode (terms growing far above the state).
std::size_t ExtendedModel::TaylorSolution::series(double t_c, const Eigen::MatrixXd& Z, double h) {
  Expansion ex;
  expand_about(sys.A0, sys.A1, sys.A2, sys.Ad, sys.I_inv, sys.spin0_rad_s, sys.spin_accel_rad_s2, sys.aero_k,
               sys.F_const, sys.F_spin2, sys.imbalance, t_c, ex);
  const Eigen::Index n = Z.cols();
  scratch.resize((kTaylorMaxOrder + 1) * static_cast<std::size_t>(n) * 8);
  for (Eigen::Index j = 0; j < n; ++j)
    Eigen::Map<Vector8>(scratch.data() + static_cast<std::size_t>(j) * 8) = Z.col(j);
  const double start = Z.cwiseAbs().maxCoeff();
  if (!blocks) return taylor_terms<Kernel::kDense>(ex, scratch.data(), n, h, start);
  if (sys.aero_k != 0.0) return taylor_terms<Kernel::kBlocksAero>(ex, scratch.data(), n, h, start);
  return taylor_terms<Kernel::kBlocks>(ex, scratch.data(), n, h, start);
}

// Steps of the branch (dir +1 forward, -1 backward) until it reaches t_target; each step keeps
// the output rows of its series, and the branch the state at its end.
void ExtendedModel::TaylorSolution::extend(Branch& b, double dir, double t_target) {
  const Eigen::Index n = b.Z.cols();
  while (dir * (t_target - b.t_end) > 0.0) {
    const double remaining = t_target - b.t_end;
    const double h = std::abs(remaining) <= b.step_s ? remaining : dir * b.step_s;
    const std::size_t terms = series(b.t_end, b.Z, h);
    if (terms == 0) {
      b.step_s *= 0.5;
      if (b.step_s < 1e-7) throw ModelError("time-varying model: the Taylor series does not converge");
      continue;
    }
    Step step;
    step.out = take_buffer();
    step.t_c = b.t_end;
    step.h = h;
    step.terms = terms;
    step.out.resize(terms * static_cast<std::size_t>(n) * 4);
    for (std::size_t k = 0; k < terms; ++k)
      for (Eigen::Index j = 0; j < n; ++j) {
        const std::size_t kj = k * static_cast<std::size_t>(n) + static_cast<std::size_t>(j);
        Eigen::Map<Vector4>(step.out.data() + kj * 4) = Eigen::Map<const Vector4>(scratch.data() + kj * 8 + 4);
      }
    // The state at the step's end, summed by Horner's rule.
    for (Eigen::Index j = 0; j < n; ++j) {
      auto c = [&](std::size_t k) {
        return Eigen::Map<const Vector8>(scratch.data() + (k * static_cast<std::size_t>(n) + static_cast<std::size_t>(j)) * 8);
      };
      Vector8 z = c(terms - 1);
      for (std::size_t k = terms - 1; k-- > 0;) z = z * h + c(k);
      b.Z.col(j) = z;
    }
    b.steps.push_back(std::move(step));
    b.t_end = b.t_end + h;
  }
}

// Nose responses at the instants t_s, each read off the series of its step (dense output).
void ExtendedModel::TaylorSolution::read_off(std::span<const double> t_s, Eigen::MatrixXd& pitch,
                                             Eigen::MatrixXd& yaw) const {
  const Eigen::Index n = sys.Y0.cols();
  const auto m = static_cast<Eigen::Index>(t_s.size());
  Eigen::MatrixXd hp(m, n), hy(m, n);
  const double a = sys.spin_accel_rad_s2;
  for (Eigen::Index i = 0; i < m; ++i) {
    const double t = t_s[static_cast<std::size_t>(i)];
    const Branch& b = t >= 0.0 ? forward : backward;
    // The first step whose end reaches t (its end is t_c + h, in the branch's direction).
    const auto it = std::lower_bound(b.steps.begin(), b.steps.end(), t, [](const Step& s, double x) {
      return s.h > 0.0 ? s.t_c + s.h < x : s.t_c + s.h > x;
    });
    if (it == b.steps.end()) throw ModelError("time-varying model: an instant outside the integrated span");
    const double s = t - it->t_c;
    const double phi = sys.spin0_rad_s * t + 0.5 * a * t * t;
    const double cs = std::cos(phi), sn = std::sin(phi);
    for (Eigen::Index j = 0; j < n; ++j) {
      auto c = [&](std::size_t k) {
        return Eigen::Map<const Vector4>(it->out.data() + (k * static_cast<std::size_t>(n) + static_cast<std::size_t>(j)) * 4);
      };
      Vector4 o = c(it->terms - 1);  // x_4, x_5, e
      for (std::size_t k = it->terms - 1; k-- > 0;) o = o * s + c(k);
      // Eq. (5) with (Theta, Psi) = R(Phi) e: (P, Q) = R(Phi) (e + (x_4, x_5)).
      const double ey = o(2) + o(0), ez = o(3) + o(1);
      hp(i, j) = cs * ey - sn * ez;
      hy(i, j) = sn * ey + cs * ez;
    }
  }
  if (!paired) {
    pitch = std::move(hp);
    yaw = std::move(hy);
    return;
  }
  pitch.resize(m, full_columns);
  yaw.resize(m, full_columns);
  for (Eigen::Index j = 0; j < n; ++j) {
    // (P + i Q) of the turned input is i (P + i Q) of the first.
    pitch.col(2 * j) = hp.col(j);
    yaw.col(2 * j) = hy.col(j);
    pitch.col(2 * j + 1) = -hy.col(j);
    yaw.col(2 * j + 1) = hp.col(j);
  }
}

// The system to integrate without its spin acceleration and aero coefficient, which enter only
// through M's expansion about each step (expand_about): the same for every grid point and
// Ceres step that keeps the joint's stiffness and damping, so it is kept (the set-up, three
// linear_matrices and the joint's TwoBodyModel for the inputs, cost as much as a few steps).
struct ExtendedModel::Prepared {
  double stiffness_factor = 0.0, damping_factor = 0.0;
  TimeVaryingSystem sys;  // one column of each quarter-turn pair when `paired`
  bool paired = false, blocks = false;
  Eigen::Index full_columns = 0;
};

// The system of §T for these dynamics' joint (spin acceleration and aero coefficient left to
// the caller), from the cache or made: the quarter-turn pairs and the block structure checked.
const ExtendedModel::Prepared& ExtendedModel::prepared_system(const NonlinearValues& v) const {
  std::unique_ptr<Prepared>& kept = taylor_cache_.impl->prepared;
  if (kept && kept->stiffness_factor == v.dyn.stiffness_factor && kept->damping_factor == v.dyn.damping_factor) return *kept;
  auto prep = std::make_unique<Prepared>();
  prep->stiffness_factor = v.dyn.stiffness_factor;
  prep->damping_factor = v.dyn.damping_factor;
  TimeVaryingSystem& sys = prep->sys;
  sys = time_varying_system(v);
  prep->full_columns = sys.Y0.cols();
  prep->paired = quarter_turn_pairs(sys.A0, sys.A1, sys.A2, sys.Ad, sys.I_inv, sys.Y0, sys.F_const, sys.F_spin2);
  prep->blocks = block_structured(sys.A0, sys.A1, sys.A2, sys.Ad, sys.I_inv);
  if (prep->paired) {
    // One column of each pair is integrated; read_off turns it for the other.
    const Eigen::Index pairs = sys.Y0.cols() / 2;
    TimeVaryingSystem half = sys;
    half.Y0.resize(8, pairs);
    half.F_const.resize(6, pairs);
    half.F_spin2.resize(6, pairs);
    half.imbalance.resize(static_cast<std::size_t>(pairs));
    for (Eigen::Index j = 0; j < pairs; ++j) {
      half.Y0.col(j) = sys.Y0.col(2 * j);
      half.F_const.col(j) = sys.F_const.col(2 * j);
      half.F_spin2.col(j) = sys.F_spin2.col(2 * j);
      half.imbalance[static_cast<std::size_t>(j)] = sys.imbalance[static_cast<std::size_t>(2 * j)];
    }
    sys = std::move(half);
  }
  kept = std::move(prep);
  return *kept;
}

ExtendedModel::TaylorCache::TaylorCache() : impl(std::make_unique<Impl>()) {}
ExtendedModel::TaylorCache::~TaylorCache() = default;
ExtendedModel::TaylorCache::TaylorCache(const TaylorCache&) : impl(std::make_unique<Impl>()) {}
ExtendedModel::TaylorCache& ExtendedModel::TaylorCache::operator=(const TaylorCache&) {
  impl = std::make_unique<Impl>();  // the series belong to the model assigned over
  return *this;
}

// The cached series of these dynamics, or a new one (the least recently used dropped).
ExtendedModel::TaylorSolution& ExtendedModel::taylor_solution(const NonlinearValues& v) const {
  auto& list = taylor_cache_.impl->solutions;
  for (std::size_t i = 0; i < list.size(); ++i) {
    if (!list[i]->matches(v)) continue;
    std::rotate(list.begin() + static_cast<std::ptrdiff_t>(i), list.begin() + static_cast<std::ptrdiff_t>(i) + 1,
                list.end());
    return *list.back();
  }
  std::unique_ptr<TaylorSolution> sol;
  if (list.size() >= kTaylorCachedSeries) {
    sol = std::move(list.front());  // the least recently used, its storage reused
    list.erase(list.begin());
    sol->clear();
  } else {
    sol = std::make_unique<TaylorSolution>();
  }
  sol->stiffness_factor = v.dyn.stiffness_factor;
  sol->damping_factor = v.dyn.damping_factor;
  sol->spin_accel = v.dyn.spin_accel_rad_s2;
  sol->aero_k = v.dyn.aero_k;
  const Prepared& prep = prepared_system(v);
  sol->sys = prep.sys;
  sol->sys.spin_accel_rad_s2 = v.dyn.spin_accel_rad_s2;
  sol->sys.aero_k = v.dyn.aero_k;
  sol->paired = prep.paired;
  sol->blocks = prep.blocks;
  sol->full_columns = prep.full_columns;
  const TimeVaryingSystem& sys = sol->sys;
  // e(0) = (Theta, Psi)(0) since Phi(0) = 0: the ground-axes start is the body-axes start.
  sol->forward.Z = sol->backward.Z = sys.Y0;
  list.push_back(std::move(sol));
  return *list.back();
}

// §T: Taylor series of the body-axes system in steps of a few ms, every instant read off the
// series of its step; the series is summed until its terms fall below 1e-17 of the largest,
// so the result is exact to rounding where RK4 at 0.05 ms was exact to ~1e-7. The series of
// the last few sets of dynamics are kept (docs/diagnose.md §T, "Reuse").
void ExtendedModel::integrate_taylor(const NonlinearValues& v, std::span<const double> t_s, Eigen::MatrixXd& pitch,
                                     Eigen::MatrixXd& yaw) const {
  const std::lock_guard<std::mutex> lock(taylor_cache_.impl->mutex);
  TaylorSolution& sol = taylor_solution(v);
  double t_min = 0.0, t_max = 0.0;
  bool any_forward = false;
  for (double t : t_s) {
    if (t >= 0.0) {
      t_max = any_forward ? std::max(t_max, t) : t;
      any_forward = true;
    } else {
      t_min = std::min(t_min, t);
    }
  }
  if (any_forward) sol.extend(sol.forward, 1.0, t_max);
  if (t_min < 0.0) sol.extend(sol.backward, -1.0, t_min);
  sol.read_off(t_s, pitch, yaw);
}

}  // namespace lever
