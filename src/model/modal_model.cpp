// The modal model: slender spinning beam on the launcher and in free flight, with the
// transformation at end-of-guidance. Derivation and symbols: docs/modal-model.md (M1-M8).
#include "lever/model/modal_model.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <fmt/format.h>

#include "lever/model/detail/odeint.hpp"  // GCC 12 false-positive warning silenced there
#include "lever/errors.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

using Complex = std::complex<double>;
namespace {
constexpr Complex kI(0.0, 1.0);
/// a . q for a real row or column a and complex q, without forming complex copies.
template <class V>
Complex cdot(const V& a, const Eigen::VectorXcd& q) {
  Complex s = 0.0;
  for (Eigen::Index k = 0; k < q.size(); ++k) s += a(k) * q(k);
  return s;
}
using VecN = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, ModalModel::kMaxModes, 1>;
using MatN = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, ModalModel::kMaxModes, ModalModel::kMaxModes>;
}  // namespace

// ---------------------------------------------------------------------------------------
// Beam data (section M7)

MassProperties mass_properties(const Beam& beam, double x0, double x1) {
  double m = 0.0, s1 = 0.0, s2 = 0.0;
  double start = beam.x_aft_m;
  for (const BeamSegment& seg : beam.segments) {
    const double a = std::max(start, x0), b = std::min(seg.x_end_m, x1);
    if (b > a) {
      const double mu = seg.mass_per_length_kg_m;
      m += mu * (b - a);
      s1 += mu * (b * b - a * a) / 2.0;
      s2 += mu * (b * b * b - a * a * a) / 3.0;
    }
    start = seg.x_end_m;
  }
  MassProperties p;
  p.mass_kg = m;
  p.centre_m = m > 0.0 ? s1 / m : 0.0;
  p.inertia_kg_m2 = m > 0.0 ? s2 - m * p.centre_m * p.centre_m : 0.0;
  return p;
}

MassProperties mass_properties(const Beam& beam) { return mass_properties(beam, beam.x_aft_m, beam.x_nose_m()); }

std::optional<BeamProblem> first_beam_problem(const Beam& b) {
  auto finite = [](double v) { return std::isfinite(v); };
  if (!finite(b.x_aft_m) || b.x_aft_m > 0.0)
    return BeamProblem{"x_aft_m", fmt::format("x_aft_m must be <= 0: P (x = 0) must be on the beam (got {})", b.x_aft_m)};
  if (b.segments.empty()) return BeamProblem{"segment", "the beam needs at least one [[segment]]"};
  double start = b.x_aft_m;
  for (std::size_t i = 0; i < b.segments.size(); ++i) {
    const BeamSegment& s = b.segments[i];
    const std::string at = fmt::format("segment[{}]", i);
    if (!finite(s.x_end_m) || !(s.x_end_m > start))
      return BeamProblem{at + ".x_end_m", fmt::format("{}.x_end_m must be beyond the previous end {} (got {})", at, start, s.x_end_m)};
    if (!finite(s.mass_per_length_kg_m) || s.mass_per_length_kg_m < 0.0)
      return BeamProblem{at + ".mass_per_length_kg_m",
                         fmt::format("{}.mass_per_length_kg_m must be >= 0 (got {})", at, s.mass_per_length_kg_m)};
    if (!finite(s.EI_N_m2) || !(s.EI_N_m2 > 0.0))
      return BeamProblem{at + ".EI_N_m2", fmt::format("{}.EI_N_m2 must be positive (got {})", at, s.EI_N_m2)};
    start = s.x_end_m;
  }
  if (!(mass_properties(b).mass_kg > 0.0)) return BeamProblem{"segment", "the beam has no mass"};
  if (!finite(b.x_Q_m) || !(b.x_Q_m > 0.0) || b.x_Q_m > b.x_nose_m())
    return BeamProblem{"x_Q_m", fmt::format("x_Q_m must lie in (0, nose = {}] (got {})", b.x_nose_m(), b.x_Q_m)};
  if (!finite(b.axial_inertia_kg_m2) || !(b.axial_inertia_kg_m2 > 0.0))
    return BeamProblem{"axial_inertia_kg_m2", fmt::format("axial_inertia_kg_m2 must be positive (got {})", b.axial_inertia_kg_m2)};
  if (!finite(b.damping_s) || b.damping_s < 0.0)
    return BeamProblem{"damping_s", fmt::format("damping_s must be >= 0 (got {})", b.damping_s)};
  return std::nullopt;
}


void validate(const Beam& beam, const std::string& source) {
  if (auto p = first_beam_problem(beam)) throw InputError(source, 0, 0, p->message);
}

double two_body_bending_frequency_hz(const Rocket& rocket) {
  Rocket r = rocket;
  r.spin_rate_rad_s = 0.0;
  r.thrust_N = 0.0;
  r.damping_N_m_s_per_rad = 0.0;
  const LinearMatrices mats = linear_matrices(r);
  const Eigen::VectorXcd s = Eigen::EigenSolver<Matrix6>(mats.I.lu().solve(mats.B)).eigenvalues();
  double omega = 0.0;
  for (int k = 0; k < 6; ++k) omega = std::max(omega, std::abs(s(k).imag()));
  return omega / (2.0 * std::numbers::pi);
}

double two_body_mode_rotation_ratio(const Rocket& rocket) {
  // Lagrangian in the absolute rotations (a1, a2) with the joint translation eliminated by zero
  // total momentum (as in tests/test_two_body.cpp): T = 1/2 a' M a, V = 1/2 k (a2 - a1)^2. The
  // stiffness has rank one, so the bending mode is M^-1 (-1, 1).
  const double m1 = rocket.body1.mass_kg, m2 = rocket.body2.mass_kg, m = m1 + m2;
  const double l1 = rocket.body1.l_m, r2 = rocket.body2.r_m;
  Eigen::Matrix2d M;
  M << rocket.body1.transverse_inertia_kg_m2 + m1 * l1 * l1 - m1 * m1 * l1 * l1 / m, m1 * l1 * m2 * r2 / m,
      m1 * l1 * m2 * r2 / m, rocket.body2.transverse_inertia_kg_m2 + m2 * r2 * r2 - m2 * m2 * r2 * r2 / m;
  const Eigen::Vector2d a = M.inverse() * Eigen::Vector2d(-1.0, 1.0);
  return a(0) / a(1);
}

Beam equivalent_beam(const Rocket& rocket, BeamStiffness stiffness) {
  // Section M7: body j -> a uniform piece of length L_j = sqrt(12 J_j / m_j) centred on C_j.
  const RigidBody& b1 = rocket.body1;
  const RigidBody& b2 = rocket.body2;
  const double xc1 = b1.r_m, xc2 = b1.r_m + b1.l_m + b2.r_m;
  const double len1 = std::sqrt(12.0 * b1.transverse_inertia_kg_m2 / b1.mass_kg);
  const double len2 = std::sqrt(12.0 * b2.transverse_inertia_kg_m2 / b2.mass_kg);
  const double aft = xc1 - len1 / 2.0, end1 = xc1 + len1 / 2.0, start2 = xc2 - len2 / 2.0, nose = xc2 + len2 / 2.0;
  const double x_q = b1.r_m + b1.l_m + b2.r_m + b2.l_m;
  if (end1 > start2)
    throw ModelError(fmt::format("{}: no equivalent beam: the uniform pieces of the two bodies would overlap "
                                 "({:.4f} m > {:.4f} m); give the beam (a beam v1 file) explicitly", rocket.name, end1, start2));
  if (aft > 0.0 || x_q > nose || x_q <= 0.0)
    throw ModelError(fmt::format("{}: no equivalent beam: P or Q would lie off the beam; give the beam (a beam v1 file) explicitly",
                                 rocket.name));
  Beam beam;
  beam.name = rocket.name + " equivalent beam";
  beam.x_aft_m = aft;
  beam.x_Q_m = x_q;
  beam.axial_inertia_kg_m2 = b1.axial_inertia_kg_m2 + b2.axial_inertia_kg_m2;
  beam.damping_s = rocket.damping_N_m_s_per_rad / rocket.stiffness_N_m_per_rad;
  beam.segments.push_back({end1, b1.mass_kg / len1, 1.0});
  if (start2 > end1) beam.segments.push_back({start2, 0.0, 1.0});
  beam.segments.push_back({nose, b2.mass_kg / len2, 1.0});

  // EI = r E (motor piece), E (forward of it). K_E = r K_A + K_B is linear in r and omega^2 in
  // E, so one model with E = 1, r = 1 gives everything: r from the mode shape (bisection on
  // log r; the ratio is monotonic in r), then E from the frequency.
  const ModalModel unit(beam, 0.0, 0.0, 3);
  const Eigen::MatrixXd KA = unit.stiffness_matrix(ModalPhase::kFreeFlight, aft, end1);
  const Eigen::MatrixXd KB = unit.stiffness_matrix(ModalPhase::kFreeFlight, end1, nose);
  const Eigen::MatrixXd M = unit.equations(ModalPhase::kFreeFlight, 0.0, 0.0, 0.0).M.topLeftCorner(3, 3);
  const Eigen::RowVectorXd rot1 = unit.rotation_row(ModalPhase::kFreeFlight, aft, end1);
  const Eigen::RowVectorXd rot2 = unit.rotation_row(ModalPhase::kFreeFlight, end1, nose);
  struct Mode1 {
    double omega2;
    double ratio;
  };
  auto mode1 = [&](double r) {
    Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> eig(r * KA + KB, M);
    const Eigen::VectorXd v = eig.eigenvectors().col(0);
    return Mode1{eig.eigenvalues()(0), rot1.dot(v) / rot2.dot(v)};
  };
  double r = 1.0;
  if (stiffness == BeamStiffness::kModeMatched) {
    const double target = two_body_mode_rotation_ratio(rocket);
    double lo = std::log(1e-2), hi = std::log(1e2);
    const double flo = mode1(std::exp(lo)).ratio - target, fhi = mode1(std::exp(hi)).ratio - target;
    if ((flo < 0.0) == (fhi < 0.0))
      throw ModelError(fmt::format("{}: no equivalent beam: no motor/forward stiffness ratio in [0.01, 100] gives the "
                                   "two-body mode shape (a1/a2 = {:.4f}); give the beam (a beam v1 file) explicitly",
                                   rocket.name, target));
    for (int it = 0; it < 100 && hi - lo > 1e-13; ++it) {
      const double mid = 0.5 * (lo + hi);
      if (((mode1(std::exp(mid)).ratio - target) < 0.0) == (flo < 0.0)) lo = mid;
      else hi = mid;
    }
    r = std::exp(0.5 * (lo + hi));
  }
  const double omega = 2.0 * std::numbers::pi * two_body_bending_frequency_hz(rocket);
  const double E = omega * omega / mode1(r).omega2;
  for (BeamSegment& s : beam.segments) s.EI_N_m2 = s.x_end_m <= end1 ? r * E : E;
  return beam;
}

// ---------------------------------------------------------------------------------------
// The model (sections M3-M6)

struct ModalModel::Phase {
  Phase(ModalPhase k, UniformBeamModes m) : kind(k), modes(std::move(m)) {}
  ModalPhase kind;
  UniformBeamModes modes;
  Eigen::VectorXd rigid_a, rigid_b;      // free flight: psi_k = phi_k - a_k - b_k (x - x_C)  (M4)
  Eigen::MatrixXd phi0, phi1, phi2;      // shapes at the quadrature nodes (node x mode)
  Eigen::MatrixXd M, KE, KT;             // KT: per unit thrust (axial force + follower)  (M5)
  Eigen::VectorXd psiP, dpsiP, psiQ, dpsiN;
  MatN Minv, AE, AT;
  VecN bP;
};

const ModalModel::Phase& ModalModel::phase(ModalPhase p) const { return p == ModalPhase::kGuidance ? *guidance_ : *free_; }

ModalModel::ModalModel(Beam beam, double thrust_N, double spin_rad_s, int modes)
    : beam_(std::move(beam)), thrust_N_(thrust_N), spin_rad_s_(spin_rad_s), n_(modes) {
  validate(beam_, beam_.name.empty() ? "beam" : beam_.name);
  if (modes < 1 || modes > kMaxModes) throw ModelError(fmt::format("modal model: 1..{} modes (got {})", kMaxModes, modes));
  if (!std::isfinite(thrust_N) || !std::isfinite(spin_rad_s)) throw ModelError("modal model: thrust and spin must be finite");
  mass_ = mass_properties(beam_);
  place_quadrature();
  guidance_ = build_phase(ModalPhase::kGuidance);
  free_ = build_phase(ModalPhase::kFreeFlight);
}

void ModalModel::place_quadrature() {
  const double L = beam_.length_m(), aft = beam_.x_aft_m;
  // Gauss panels between the breakpoints (piece ends, P, Q), at most L/40 long.
  std::vector<double> cuts{aft, 0.0, beam_.x_Q_m};
  for (const BeamSegment& s : beam_.segments) cuts.push_back(s.x_end_m);
  std::sort(cuts.begin(), cuts.end());
  cuts.erase(std::unique(cuts.begin(), cuts.end(), [&](double a, double b) { return b - a < 1e-12 * L; }), cuts.end());
  const GaussRule g = gauss_legendre(8);
  for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
    const double a = cuts[c], b = cuts[c + 1];
    const int panels = std::max(1, static_cast<int>(std::ceil((b - a) / (L / 40.0))));
    const double h = (b - a) / panels;
    for (int p = 0; p < panels; ++p) {
      for (std::size_t i = 0; i < g.nodes.size(); ++i) {
        const double x = a + h * (p + 0.5 * (g.nodes[i] + 1.0));
        x_nodes_.push_back(x);
        w_nodes_.push_back(0.5 * h * g.weights[i]);
      }
    }
  }
  // Properties at the nodes. Axial force per unit thrust (M5): n(x) = m_aft(x)/m - [x > 0].
  std::size_t seg = 0;
  for (double x : x_nodes_) {
    while (seg + 1 < beam_.segments.size() && x > beam_.segments[seg].x_end_m) ++seg;
    mu_nodes_.push_back(beam_.segments[seg].mass_per_length_kg_m);
    ei_nodes_.push_back(beam_.segments[seg].EI_N_m2);
    axial_nodes_.push_back(mass_properties(beam_, aft, x).mass_kg / mass_.mass_kg - (x > 0.0 ? 1.0 : 0.0));
  }
}

// The shapes and their first two derivatives at the quadrature nodes; in free flight with the
// mass-weighted rigid part removed, so that the frame is the principal axes (M4).
void ModalModel::sample_shapes(Phase& ph) const {
  const double aft = beam_.x_aft_m, xc = mass_.centre_m, it = mass_.inertia_kg_m2, m = mass_.mass_kg;
  const int N = static_cast<int>(x_nodes_.size());
  ph.rigid_a = Eigen::VectorXd::Zero(n_);
  ph.rigid_b = Eigen::VectorXd::Zero(n_);
  ph.phi0.resize(N, n_);
  ph.phi1.resize(N, n_);
  ph.phi2.resize(N, n_);
  for (int k = 0; k < n_; ++k) {
    for (int i = 0; i < N; ++i) {
      for (int d = 0; d < 3; ++d) {
        const double v = ph.modes.shape(k, x_nodes_[static_cast<std::size_t>(i)] - aft, d);
        (d == 0 ? ph.phi0 : d == 1 ? ph.phi1 : ph.phi2)(i, k) = v;
      }
    }
    if (ph.kind != ModalPhase::kFreeFlight) continue;
    double s0 = 0.0, s1 = 0.0;
    for (int i = 0; i < N; ++i) {
      const double wm = w_nodes_[static_cast<std::size_t>(i)] * mu_nodes_[static_cast<std::size_t>(i)];
      s0 += wm * ph.phi0(i, k);
      s1 += wm * (x_nodes_[static_cast<std::size_t>(i)] - xc) * ph.phi0(i, k);
    }
    ph.rigid_a(k) = s0 / m;
    ph.rigid_b(k) = s1 / it;
    for (int i = 0; i < N; ++i) {
      ph.phi0(i, k) -= ph.rigid_a(k) + ph.rigid_b(k) * (x_nodes_[static_cast<std::size_t>(i)] - xc);
      ph.phi1(i, k) -= ph.rigid_b(k);
    }
  }
}

// Mass, bending and thrust matrices by quadrature, the end values of the shapes, and the
// matrices of the first-order form (M5).
void ModalModel::assemble_matrices(Phase& ph) const {
  const int N = static_cast<int>(x_nodes_.size());
  ph.M = Eigen::MatrixXd::Zero(n_, n_);
  ph.KE = Eigen::MatrixXd::Zero(n_, n_);
  ph.KT = Eigen::MatrixXd::Zero(n_, n_);
  for (int i = 0; i < N; ++i) {
    const double w = w_nodes_[static_cast<std::size_t>(i)];
    const auto r0 = ph.phi0.row(i), r1 = ph.phi1.row(i), r2 = ph.phi2.row(i);
    ph.M.noalias() += (w * mu_nodes_[static_cast<std::size_t>(i)]) * r0.transpose() * r0;
    ph.KE.noalias() += (w * ei_nodes_[static_cast<std::size_t>(i)]) * r2.transpose() * r2;
    ph.KT.noalias() += (w * axial_nodes_[static_cast<std::size_t>(i)]) * r1.transpose() * r1;
  }
  ph.psiP.resize(n_);
  ph.dpsiP.resize(n_);
  ph.psiQ.resize(n_);
  ph.dpsiN.resize(n_);
  for (int k = 0; k < n_; ++k) {
    ph.psiP(k) = shape_of(ph, k, 0.0, 0);
    ph.dpsiP(k) = shape_of(ph, k, 0.0, 1);
    ph.psiQ(k) = shape_of(ph, k, beam_.x_Q_m, 0);
    ph.dpsiN(k) = shape_of(ph, k, beam_.x_nose_m(), 1);
  }
  if (ph.kind == ModalPhase::kGuidance) {
    // P is pinned: the thrust's transverse force goes into the launcher (M5).
    ph.psiP.setZero();
    ph.psiQ.setZero();
  } else {
    ph.KT.noalias() -= ph.psiP * ph.dpsiP.transpose();  // follower thrust at P (M5)
  }
  ph.Minv = ph.M.inverse();
  ph.AE = ph.Minv * ph.KE;
  ph.AT = ph.Minv * ph.KT;
  ph.bP = ph.Minv * ph.psiP;
}

std::shared_ptr<const ModalModel::Phase> ModalModel::build_phase(ModalPhase kind) const {
  const double L = beam_.length_m(), aft = beam_.x_aft_m;
  std::vector<double> pins;
  if (kind == ModalPhase::kGuidance) pins = {0.0 - aft, beam_.x_Q_m - aft};
  auto ph = std::make_shared<Phase>(kind, UniformBeamModes(L, pins, n_));
  sample_shapes(*ph);
  assemble_matrices(*ph);
  return ph;
}

double ModalModel::shape_of(const Phase& ph, int k, double x, int deriv) const {
  double v = ph.modes.shape(k, x - beam_.x_aft_m, deriv);
  if (ph.kind == ModalPhase::kFreeFlight) {
    if (deriv == 0) v -= ph.rigid_a(k) + ph.rigid_b(k) * (x - mass_.centre_m);
    if (deriv == 1) v -= ph.rigid_b(k);
  }
  return v;
}

double ModalModel::shape(ModalPhase p, int k, double x, int deriv) const {
  if (k < 0 || k >= n_) throw ModelError(fmt::format("modal model: no mode {}", k));
  return shape_of(phase(p), k, x, deriv);
}

std::complex<double> ModalModel::deflection(ModalPhase p, const Eigen::VectorXcd& q, double x, int deriv) const {
  const Phase& ph = phase(p);
  Complex u = 0.0;
  for (int k = 0; k < n_; ++k) u += q(k) * shape_of(ph, k, x, deriv);
  return u;
}

const UniformBeamModes& ModalModel::uniform_modes(ModalPhase p) const { return phase(p).modes; }

Eq7Matrices ModalModel::equations(ModalPhase p, double spin, double spin_accel, double thrust) const {
  // M5: complex form M q'' + (D_s + 2 i W M) q' + (K_E + F K_T + (i dW - W^2) M) q = F alpha^ psi(P),
  // alpha^ = alpha_z - i alpha_y; a complex coefficient a + i b is the real block [[a, -b], [b, a]].
  const Phase& ph = phase(p);
  const int n = n_;
  Eq7Matrices e;
  e.M = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  e.D = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  e.K = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  e.F = Eigen::MatrixXd::Zero(2 * n, 2);
  const Eigen::MatrixXd Ds = beam_.damping_s * ph.KE;
  const Eigen::MatrixXd Kr = ph.KE + thrust * ph.KT - spin * spin * ph.M;
  e.M.topLeftCorner(n, n) = ph.M;
  e.M.bottomRightCorner(n, n) = ph.M;
  e.D.topLeftCorner(n, n) = Ds;
  e.D.bottomRightCorner(n, n) = Ds;
  e.D.topRightCorner(n, n) = -2.0 * spin * ph.M;
  e.D.bottomLeftCorner(n, n) = 2.0 * spin * ph.M;
  e.K.topLeftCorner(n, n) = Kr;
  e.K.bottomRightCorner(n, n) = Kr;
  e.K.topRightCorner(n, n) = -spin_accel * ph.M;
  e.K.bottomLeftCorner(n, n) = spin_accel * ph.M;
  e.F.block(0, 1, n, 1) = thrust * ph.psiP;   // Re: F alpha_z psi(P)
  e.F.block(n, 0, n, 1) = -thrust * ph.psiP;  // Im: -F alpha_y psi(P)
  return e;
}

std::vector<double> ModalModel::frequencies_hz(ModalPhase p, double thrust) const {
  const Phase& ph = phase(p);
  const Eigen::MatrixXd A = ph.M.lu().solve(ph.KE + thrust * ph.KT);
  const Eigen::VectorXcd ev = Eigen::EigenSolver<Eigen::MatrixXd>(A).eigenvalues();
  std::vector<double> f;
  for (int k = 0; k < ev.size(); ++k) f.push_back(std::sqrt(std::max(0.0, ev(k).real())) / (2.0 * std::numbers::pi));
  std::sort(f.begin(), f.end());
  return f;
}

Eigen::MatrixXd ModalModel::stiffness_matrix(ModalPhase p, double x0, double x1) const {
  const Phase& ph = phase(p);
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n_, n_);
  for (std::size_t i = 0; i < x_nodes_.size(); ++i) {
    if (x_nodes_[i] < x0 || x_nodes_[i] > x1) continue;
    const auto r2 = ph.phi2.row(static_cast<Eigen::Index>(i));
    K.noalias() += (w_nodes_[i] * ei_nodes_[i]) * r2.transpose() * r2;
  }
  return K;
}

Eigen::RowVectorXd ModalModel::rotation_row(ModalPhase p, double x0, double x1) const {
  const Phase& ph = phase(p);
  const MassProperties part = mass_properties(beam_, x0, x1);
  if (!(part.inertia_kg_m2 > 0.0)) throw ModelError("modal model: rotation_row of a part without inertia");
  Eigen::RowVectorXd row = Eigen::RowVectorXd::Zero(n_);
  for (std::size_t i = 0; i < x_nodes_.size(); ++i) {
    if (x_nodes_[i] < x0 || x_nodes_[i] > x1) continue;
    row += (w_nodes_[i] * mu_nodes_[i] * (x_nodes_[i] - part.centre_m)) * ph.phi0.row(static_cast<Eigen::Index>(i));
  }
  return row / part.inertia_kg_m2;
}

std::pair<Complex, Complex> ModalModel::rigid_fit(const Eigen::VectorXcd& q) const {
  const Phase& ph = *guidance_;
  Complex a = 0.0, b = 0.0;
  for (std::size_t i = 0; i < x_nodes_.size(); ++i) {
    const double wm = w_nodes_[i] * mu_nodes_[i];
    const Complex u = cdot(ph.phi0.row(static_cast<Eigen::Index>(i)), q);
    a += wm * u;
    b += wm * (x_nodes_[i] - mass_.centre_m) * u;
  }
  return {a / mass_.mass_kg, b / mass_.inertia_kg_m2};
}

ModalState ModalModel::launch(const ModalState& g, LaunchTransform transform) const {
  if (g.phase != ModalPhase::kGuidance) throw ModelError("modal model: launch() needs a guidance-phase state");
  const Phase& G = *guidance_;
  const Phase& F = *free_;
  const double xc = mass_.centre_m;
  const auto [a, b] = rigid_fit(g.q);
  const auto [a_dot, b_dot] = rigid_fit(g.q_dot);
  (void)a;
  (void)a_dot;
  ModalState f;
  f.phase = ModalPhase::kFreeFlight;
  f.t_s = g.t_s;
  f.roll_rad = g.roll_rad;
  f.spin_rad_s = g.spin_rad_s;
  // M6: the principal axes of the deformed rocket: tilt of the best-fit line b, its rate.
  const Complex e = std::exp(kI * g.roll_rad);
  f.tilt = kI * e * b;
  f.rate = kI * b_dot - g.spin_rad_s * b;
  Eigen::MatrixXd T(n_, n_);  // q_free = T q_guidance (real, applied to both y and z)
  if (transform == LaunchTransform::kPaperConditions) {
    if (n_ != 3) throw ModelError("modal model: the paper's launch conditions need exactly 3 modes");
    Eigen::Matrix3d S;
    Eigen::Matrix3d R;
    // Rows: displacement at P, at Q (relative to the launch line), slope at the nose.
    Eigen::VectorXd arow(n_), brow(n_);
    for (int k = 0; k < n_; ++k) {
      double s0 = 0.0, s1 = 0.0;
      for (std::size_t i = 0; i < x_nodes_.size(); ++i) {
        const double wm = w_nodes_[i] * mu_nodes_[i];
        s0 += wm * G.phi0(static_cast<Eigen::Index>(i), k);
        s1 += wm * (x_nodes_[i] - xc) * G.phi0(static_cast<Eigen::Index>(i), k);
      }
      arow(k) = s0 / mass_.mass_kg;
      brow(k) = s1 / mass_.inertia_kg_m2;
    }
    const double xs[2] = {0.0, beam_.x_Q_m};
    for (int r = 0; r < 2; ++r) {
      for (int k = 0; k < n_; ++k) {
        S(r, k) = shape_of(F, k, xs[r], 0);
        R(r, k) = shape_of(G, k, xs[r], 0) - arow(k) - brow(k) * (xs[r] - xc);
      }
    }
    for (int k = 0; k < n_; ++k) {
      S(2, k) = shape_of(F, k, beam_.x_nose_m(), 1);
      R(2, k) = shape_of(G, k, beam_.x_nose_m(), 1) - brow(k);
    }
    T = S.fullPivLu().solve(R);
  } else {
    // Mass-weighted least squares: M_f q_f = integral mu psi_j u_g (the rigid part drops, M4).
    Eigen::MatrixXd P = Eigen::MatrixXd::Zero(n_, n_);
    for (std::size_t i = 0; i < x_nodes_.size(); ++i) {
      const auto idx = static_cast<Eigen::Index>(i);
      P.noalias() += (w_nodes_[i] * mu_nodes_[i]) * F.phi0.row(idx).transpose() * G.phi0.row(idx);
    }
    T = F.M.ldlt().solve(P);
  }
  f.q = T.cast<Complex>() * g.q;
  f.q_dot = T.cast<Complex>() * g.q_dot;
  return f;
}

Complex ModalModel::nose_angle(const ModalState& s) const {
  const Phase& ph = phase(s.phase);
  const Complex slope = cdot(ph.dpsiN, s.q);
  return s.tilt + kI * std::exp(kI * s.roll_rad) * slope;
}

Complex ModalModel::nose_rate(const ModalState& s) const {
  const Phase& ph = phase(s.phase);
  const Complex e = std::exp(kI * s.roll_rad);
  return e * s.rate + kI * e * (cdot(ph.dpsiN, s.q_dot) + kI * s.spin_rad_s * cdot(ph.dpsiN, s.q));
}

double ModalModel::thrust_at(const ModalInputs& in, double t_s) const {
  return in.thrust_N ? in.thrust_N(t_s + in.guidance_s) : thrust_N_;
}

ModalState ModalModel::initial_state(const ModalInputs& in) const {
  if (!(in.guidance_s >= 0.0) || !std::isfinite(in.guidance_s))
    throw ModelError(fmt::format("modal model: the time on the launcher must be >= 0 (got {} ms)", in.guidance_s * 1e3));
  if (!std::isfinite(in.mode1_amplitude_m)) throw ModelError("mode-1 amplitude must be finite");
  const Phase& G = *guidance_;
  const double T = in.guidance_s;
  const double spin_accel = in.spin_torque_N_m / beam_.axial_inertia_kg_m2;
  ModalState s;
  s.phase = ModalPhase::kGuidance;
  s.t_s = -T;
  s.spin_rad_s = spin_rad_s_;
  s.roll_rad = -(spin_rad_s_ * T + 0.5 * spin_accel * T * T);  // so that Phi = 0 at EOG
  // M5: the first guidance mode of the real beam (with the initial thrust's geometric stiffness).
  const Eigen::MatrixXd K = G.KE + thrust_at(in, -T) * G.KT;
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> eig(K, G.M);
  Eigen::VectorXd v = eig.eigenvectors().col(0);
  double peak = 0.0;
  auto consider = [&](double x) {
    double u = 0.0;
    for (int k = 0; k < n_; ++k) u += v(k) * shape_of(G, k, x, 0);
    if (std::abs(u) > std::abs(peak)) peak = u;
  };
  consider(beam_.x_aft_m);
  consider(beam_.x_nose_m());
  for (double x : x_nodes_) consider(x);
  v /= peak;  // largest deflection +1
  // Vertical plane (ground Z), at rest in the ground frame: u_ground = i A shape.
  s.q = (std::exp(-kI * s.roll_rad) * kI * in.mode1_amplitude_m) * v.cast<Complex>();
  s.q_dot = -kI * s.spin_rad_s * s.q;
  return s;
}

// ---------------------------------------------------------------------------------------
// Integration (section M5)

namespace {

using StateVector = std::vector<double>;

}  // namespace

struct ModalOde {
  const ModalModel& model;
  const ModalModel::Phase& ph;
  const ModalInputs& in;
  double spin_accel;
  double thrust_const;
  int n;

  double thrust(double t) const { return in.thrust_N ? in.thrust_N(t + in.guidance_s) : thrust_const; }

  void operator()(const StateVector& y, StateVector& dy, double t) const {
    using Map = Eigen::Map<const Eigen::VectorXd>;
    using MapOut = Eigen::Map<Eigen::VectorXd>;
    const Map qr(y.data(), n), qi(y.data() + n, n), vr(y.data() + 2 * n, n), vi(y.data() + 3 * n, n);
    const double F = thrust(t);
    const double W = y[static_cast<std::size_t>(4 * n + 1)];
    const double beta = model.beam().damping_s;
    MatN AK = ph.AE;
    AK.noalias() += F * ph.AT;
    MapOut(dy.data(), n) = vr;
    MapOut(dy.data() + n, n) = vi;
    VecN ar(n), ai(n);
    ar.noalias() = -beta * (ph.AE * vr);
    ar.noalias() -= AK * qr;
    ar += 2.0 * W * vi + W * W * qr + spin_accel * qi + (F * in.alpha_z_rad) * ph.bP;
    ai.noalias() = -beta * (ph.AE * vi);
    ai.noalias() -= AK * qi;
    ai += -2.0 * W * vr + W * W * qi - spin_accel * qr - (F * in.alpha_y_rad) * ph.bP;
    MapOut(dy.data() + 2 * n, n) = ar;
    MapOut(dy.data() + 3 * n, n) = ai;
    dy[static_cast<std::size_t>(4 * n)] = W;
    dy[static_cast<std::size_t>(4 * n + 1)] = spin_accel;
    if (ph.kind == ModalPhase::kFreeFlight) {
      // M5: Euler's equations of the principal axes, torque of the thrust at the deflected P.
      const std::size_t o = static_cast<std::size_t>(4 * n + 2);
      const Complex w(y[o], y[o + 1]);
      const Complex uP(ph.psiP.dot(qr), ph.psiP.dot(qi)), duP(ph.dpsiP.dot(qr), ph.dpsiP.dot(qi));
      const Complex alpha(in.alpha_z_rad, -in.alpha_y_rad);
      const MassProperties& mp = model.mass();
      const double IA = model.beam().axial_inertia_kg_m2, IT = mp.inertia_kg_m2;
      const Complex torque = -kI * F * (mp.centre_m * (duP + alpha) + uP);
      const Complex dw = (torque - kI * (IT - IA) * W * w) / IT;
      const Complex dg = std::exp(kI * y[static_cast<std::size_t>(4 * n)]) * w;
      dy[o] = dw.real();
      dy[o + 1] = dw.imag();
      dy[o + 2] = dg.real();
      dy[o + 3] = dg.imag();
    }
  }
};

namespace {

StateVector pack(const ModalState& s, int n) {
  StateVector y(static_cast<std::size_t>(4 * n + (s.phase == ModalPhase::kFreeFlight ? 6 : 2)));
  for (int k = 0; k < n; ++k) {
    y[static_cast<std::size_t>(k)] = s.q(k).real();
    y[static_cast<std::size_t>(n + k)] = s.q(k).imag();
    y[static_cast<std::size_t>(2 * n + k)] = s.q_dot(k).real();
    y[static_cast<std::size_t>(3 * n + k)] = s.q_dot(k).imag();
  }
  y[static_cast<std::size_t>(4 * n)] = s.roll_rad;
  y[static_cast<std::size_t>(4 * n + 1)] = s.spin_rad_s;
  if (s.phase == ModalPhase::kFreeFlight) {
    const std::size_t o = static_cast<std::size_t>(4 * n + 2);
    y[o] = s.rate.real();
    y[o + 1] = s.rate.imag();
    y[o + 2] = s.tilt.real();
    y[o + 3] = s.tilt.imag();
  }
  return y;
}

ModalState unpack(const StateVector& y, ModalPhase phase, int n, double t) {
  ModalState s;
  s.phase = phase;
  s.t_s = t;
  s.q.resize(n);
  s.q_dot.resize(n);
  for (int k = 0; k < n; ++k) {
    s.q(k) = Complex(y[static_cast<std::size_t>(k)], y[static_cast<std::size_t>(n + k)]);
    s.q_dot(k) = Complex(y[static_cast<std::size_t>(2 * n + k)], y[static_cast<std::size_t>(3 * n + k)]);
  }
  s.roll_rad = y[static_cast<std::size_t>(4 * n)];
  s.spin_rad_s = y[static_cast<std::size_t>(4 * n + 1)];
  if (phase == ModalPhase::kFreeFlight) {
    const std::size_t o = static_cast<std::size_t>(4 * n + 2);
    s.rate = Complex(y[o], y[o + 1]);
    s.tilt = Complex(y[o + 2], y[o + 3]);
  }
  return s;
}

/// Integrate y from t0 through `times` (ascending, all >= t0) and return the states there.
template <class System>
std::vector<StateVector> integrate_to(const System& sys, StateVector y, double t0, const std::vector<double>& times,
                                      const ModalInputs& in) {
  namespace ode = boost::numeric::odeint;
  std::vector<double> grid{t0};
  for (double t : times)
    if (t > grid.back()) grid.push_back(t);
  std::vector<StateVector> at_grid;
  at_grid.reserve(grid.size());
  if (grid.size() == 1) {
    at_grid.push_back(y);
  } else {
    auto stepper = ode::make_controlled(in.abs_tol, in.rel_tol, ode::runge_kutta_fehlberg78<StateVector>());
    ode::integrate_times(stepper, sys, y, grid.begin(), grid.end(), 1e-5,
                         [&](const StateVector& x, double) { at_grid.push_back(x); });
  }
  if (at_grid.size() != grid.size()) throw ModelError("modal model: integration failed");
  std::vector<StateVector> out;
  out.reserve(times.size());
  std::size_t j = 0;
  for (double t : times) {
    while (j + 1 < grid.size() && grid[j] < t) ++j;
    out.push_back(at_grid[j]);
  }
  return out;
}

}  // namespace

ModalState ModalModel::derivative(const ModalState& s, const ModalInputs& in) const {
  const ModalOde sys{*this, phase(s.phase), in, in.spin_torque_N_m / beam_.axial_inertia_kg_m2, thrust_N_, n_};
  const StateVector y = pack(s, n_);
  StateVector dy(y.size());
  sys(y, dy, s.t_s);
  ModalState d = unpack(dy, s.phase, n_, s.t_s);
  return d;
}

ModalSample ModalModel::sample(const ModalState& s) const {
  ModalSample out;
  out.state = s;
  const Complex N = nose_angle(s), dN = nose_rate(s);
  out.pitch_rad = N.real();
  out.yaw_rad = N.imag();
  out.pitch_rate_rad_s = dN.real();
  out.yaw_rate_rad_s = dN.imag();
  return out;
}

std::vector<ModalSample> ModalModel::propagate(const ModalState& s, const ModalInputs& in,
                                               std::span<const double> t_s) const {
  std::vector<double> times(t_s.begin(), t_s.end());
  for (std::size_t i = 0; i < times.size(); ++i) {
    if (!std::isfinite(times[i]) || times[i] < s.t_s || (i > 0 && times[i] < times[i - 1]))
      throw ModelError("modal model: sample times must be finite, sorted and not before the state");
  }
  const ModalOde sys{*this, phase(s.phase), in, in.spin_torque_N_m / beam_.axial_inertia_kg_m2, thrust_N_, n_};
  const auto states = integrate_to(sys, pack(s, n_), s.t_s, times, in);
  std::vector<ModalSample> out;
  out.reserve(states.size());
  for (std::size_t i = 0; i < states.size(); ++i) out.push_back(sample(unpack(states[i], s.phase, n_, times[i])));
  return out;
}

ModalRun ModalModel::simulate(const ModalInputs& in, std::span<const double> t_s) const {
  const ModalState start = initial_state(in);
  for (std::size_t i = 0; i < t_s.size(); ++i) {
    if (!std::isfinite(t_s[i]) || t_s[i] < -in.guidance_s - 1e-15 || (i > 0 && t_s[i] < t_s[i - 1]))
      throw ModelError("modal model: sample times must be finite, sorted and not before the start of guidance");
  }
  std::vector<double> before, after;
  for (double t : t_s) (t < 0.0 ? before : after).push_back(t);
  std::vector<double> guidance_times = before;
  guidance_times.push_back(0.0);
  std::vector<double> clamped = guidance_times;
  for (double& t : clamped) t = std::max(t, start.t_s);
  std::vector<ModalSample> guid = propagate(start, in, clamped);
  ModalRun run;
  run.before_eog = guid.back();
  run.after_eog = sample(launch(run.before_eog.state, in.transform));
  guid.pop_back();
  run.samples = std::move(guid);
  const std::vector<ModalSample> free = propagate(run.after_eog.state, in, after);
  run.samples.insert(run.samples.end(), free.begin(), free.end());
  return run;
}

FreeFlightInvariants ModalModel::invariants(const ModalState& s) const {
  if (s.phase != ModalPhase::kFreeFlight) throw ModelError("modal model: invariants are for free-flight states");
  const Beam& b = beam_;
  const double xc = mass_.centre_m, W = s.spin_rad_s;
  FreeFlightInvariants r;
  double kinetic = 0.5 * b.axial_inertia_kg_m2 * W * W, strain = 0.0;
  Complex H = 0.0, P = 0.0, res = 0.0;
  double Hx = b.axial_inertia_kg_m2 * W;
  // Independent of the assembled matrices: shapes evaluated afresh at a finer Gauss rule.
  const GaussRule g = gauss_legendre(12);
  std::vector<double> cuts{b.x_aft_m, 0.0, b.x_Q_m};
  for (const BeamSegment& seg : b.segments) cuts.push_back(seg.x_end_m);
  std::sort(cuts.begin(), cuts.end());
  for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
    const double x0 = cuts[c], x1 = cuts[c + 1];
    if (x1 - x0 < 1e-12) continue;
    const MassProperties piece = mass_properties(b, x0, x1);
    const double mu = piece.mass_kg / (x1 - x0);
    std::size_t si = 0;
    while (si + 1 < b.segments.size() && 0.5 * (x0 + x1) > b.segments[si].x_end_m) ++si;
    const double ei = b.segments[si].EI_N_m2;
    const int panels = 30;
    const double h = (x1 - x0) / panels;
    for (int p = 0; p < panels; ++p) {
      for (std::size_t i = 0; i < g.nodes.size(); ++i) {
        const double x = x0 + h * (p + 0.5 * (g.nodes[i] + 1.0));
        const double w = 0.5 * h * g.weights[i];
        const Complex u = deflection(ModalPhase::kFreeFlight, s.q, x, 0);
        const Complex ud = deflection(ModalPhase::kFreeFlight, s.q_dot, x, 0);
        const Complex k = deflection(ModalPhase::kFreeFlight, s.q, x, 2);
        const double xr = x - xc;
        const Complex v = ud + kI * W * u - kI * xr * s.rate;  // velocity relative to C (M8)
        kinetic += 0.5 * w * mu * std::norm(v);
        strain += 0.5 * w * ei * std::norm(k);
        H += w * mu * kI * xr * v;
        Hx += w * mu * (std::conj(u) * v).imag();
        P += w * mu * v;
        res += w * mu * xr * u;
      }
    }
  }
  r.energy_J = kinetic + strain;
  r.angular_momentum = std::exp(kI * s.roll_rad) * H - kI * b.axial_inertia_kg_m2 * W * s.tilt;
  r.axial_momentum_N_m_s = Hx;
  r.linear_momentum = P;
  r.principal_axis_residual = res;
  return r;
}

}  // namespace lever
