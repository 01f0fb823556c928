#pragma once
// Normal modes of a slender, uniform Euler-Bernoulli beam (no shear, no rotary inertia):
// the assumed-mode shape functions of the modal model (docs/modal-model.md, section M3).
//
// The beam has length L, coordinate xi in [0, L] from its aft end, and is free except at up
// to two pinned points (zero transverse displacement, free rotation). The eigenvalues beta
// (EI phi'''' = mu omega^2 phi, beta^4 = mu omega^2 / EI) are found by root-finding on the
// determinant of the span-matching conditions, never tabulated:
//   pins at both ends           beta L = pi, 2 pi, 3 pi, ...      (pinned-pinned)
//   no pins                     cos(beta L) cosh(beta L) = 1      (free-free, plus 2 rigid modes)
//   pins at interior points     a uniform beam with overhangs (the rocket on its launcher)

#include <vector>

#include <Eigen/Core>

namespace lever {

/// The first n positive roots x of cos(x) cosh(x) = 1 (free-free beam, x = beta L): bisection
/// of cos(x) - 1/cosh(x) in [k pi, (k+1) pi], k = 1..n, to machine precision.
std::vector<double> free_free_roots(int n);

/// Gauss-Legendre rule on [-1, 1] with n points (nodes ascending).
struct GaussRule {
  std::vector<double> nodes;
  std::vector<double> weights;
};
GaussRule gauss_legendre(int n);

/// The normal modes of a uniform beam of length L pinned at `pins` (0, 1 or 2 positions in
/// [0, L]; a pin within 1e-12 L of an end is that end). Shapes are normalised so that
///   integral_0^L phi_i phi_j dxi = L delta_ij
/// with the sign fixed by phi_k'(first pin) > 0, or phi_k(0) > 0 when there is no pin.
/// Immutable after construction.
class UniformBeamModes {
 public:
  UniformBeamModes(double length_m, std::vector<double> pins_m, int n_modes);

  int size() const { return static_cast<int>(beta_.size()); }
  double length() const { return length_; }
  const std::vector<double>& pins() const { return pins_; }
  /// beta_k L, k = 0 .. size()-1 (ascending).
  double beta_L(int k) const { return beta_[static_cast<std::size_t>(k)] * length_; }
  double beta(int k) const { return beta_[static_cast<std::size_t>(k)]; }

  /// d^deriv phi_k / dxi^deriv at xi (deriv 0..3; xi is clamped to [0, L]).
  double shape(int k, double xi, int deriv = 0) const;

  /// Rigid-body modes (zero frequency): 2 without pins (translation 1 and rotation about the
  /// centre, sqrt(3) (2 xi / L - 1)), 1 with one pin (rotation about it), none with two.
  /// Normalised like the elastic modes.
  int rigid_count() const;
  double rigid_shape(int r, double xi, int deriv = 0) const;

  /// The span-matching determinant at beta (scaled; its sign changes at each eigenvalue).
  double determinant(double beta) const;

 private:
  struct Span {
    double start;
    double length;
  };
  Eigen::MatrixXd matching_matrix(double beta) const;

  double length_;
  std::vector<double> pins_;
  bool pinned_start_ = false, pinned_end_ = false;
  std::vector<Span> spans_;
  std::vector<double> beta_;
  std::vector<Eigen::VectorXd> coefficients_;  // 4 per span: cos, sin, cosh, sinh of beta s
};

}  // namespace lever
