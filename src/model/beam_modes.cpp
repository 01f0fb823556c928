// Uniform-beam normal modes by root-finding on the span-matching determinant
// (docs/modal-model.md, section M3).
#include "lever/model/beam_modes.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include <Eigen/LU>
#include <Eigen/SVD>
#include <fmt/format.h>

#include "lever/errors.hpp"

namespace lever {

namespace {

constexpr double kPi = std::numbers::pi;

/// Bisection of a continuous f with f(lo) f(hi) < 0, to machine precision.
template <class F>
double bisect(F&& f, double lo, double hi) {
  double flo = f(lo);
  for (int it = 0; it < 200 && hi - lo > 4.0 * std::numeric_limits<double>::epsilon() * std::abs(hi); ++it) {
    const double mid = 0.5 * (lo + hi);
    const double fm = f(mid);
    if (fm == 0.0) return mid;
    if ((fm < 0.0) == (flo < 0.0)) {
      lo = mid;
      flo = fm;
    } else {
      hi = mid;
    }
  }
  return 0.5 * (lo + hi);
}

/// cosh(y)/cosh(z) and sinh(y)/cosh(z) for |y| <= z (+ rounding), without overflow.
double cosh_ratio(double y, double z) {
  const double a = std::abs(y);
  return std::exp(a - z) * (1.0 + std::exp(-2.0 * a)) / (1.0 + std::exp(-2.0 * z));
}
double sinh_ratio(double y, double z) {
  const double a = std::abs(y);
  const double r = std::exp(a - z) * (1.0 - std::exp(-2.0 * a)) / (1.0 + std::exp(-2.0 * z));
  return y < 0.0 ? -r : r;
}

/// Row of the span basis at local coordinate s (0 <= s <= len), derivative d, each derivative
/// divided by beta^d: cos(b s), sin(b s), cosh(b (s - h)) / cosh(b h), sinh(b (s - h)) / cosh(b h),
/// h = len / 2. The hyperbolic pair is bounded by 1 on the span, so no coefficient is large and
/// shapes evaluate without cancellation even for long spans.
Eigen::Vector4d basis_row(double beta, double len, double s, int d) {
  const double bs = beta * s;
  const double y = beta * (s - 0.5 * len), z = beta * 0.5 * len;
  const double c = std::cos(bs), sn = std::sin(bs);
  const double ch = cosh_ratio(y, z), sh = sinh_ratio(y, z);
  switch (d) {
    case 0: return {c, sn, ch, sh};
    case 1: return {-sn, c, sh, ch};
    case 2: return {-c, -sn, ch, sh};
    default: return {sn, -c, sh, ch};
  }
}

}  // namespace

std::vector<double> free_free_roots(int n) {
  std::vector<double> roots;
  auto f = [](double x) { return std::cos(x) - 1.0 / std::cosh(x); };
  for (int k = 1; k <= n; ++k) roots.push_back(bisect(f, k * kPi, (k + 1) * kPi));
  return roots;
}

GaussRule gauss_legendre(int n) {
  GaussRule rule;
  rule.nodes.resize(static_cast<std::size_t>(n));
  rule.weights.resize(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    double x = std::cos(kPi * (i + 0.75) / (n + 0.5));
    double dp = 1.0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1.0, p1 = x;
      for (int j = 2; j <= n; ++j) {
        const double p2 = ((2.0 * j - 1.0) * x * p1 - (j - 1.0) * p0) / j;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (x * p1 - p0) / (x * x - 1.0);
      const double dx = p1 / dp;
      x -= dx;
      if (std::abs(dx) < 1e-16) break;
    }
    rule.nodes[static_cast<std::size_t>(n - 1 - i)] = x;
    rule.weights[static_cast<std::size_t>(n - 1 - i)] = 2.0 / ((1.0 - x * x) * dp * dp);
  }
  return rule;
}

UniformBeamModes::UniformBeamModes(double length_m, std::vector<double> pins_m, int n_modes) : length_(length_m) {
  if (!(length_m > 0.0) || !std::isfinite(length_m))
    throw ModelError(fmt::format("uniform beam: length must be positive (got {})", length_m));
  if (n_modes < 1 || n_modes > 40) throw ModelError(fmt::format("uniform beam: 1..40 modes (got {})", n_modes));
  if (pins_m.size() > 2) throw ModelError("uniform beam: at most two pins");
  std::sort(pins_m.begin(), pins_m.end());
  const double tol = 1e-12 * length_m;
  for (double& p : pins_m) {
    if (!(p >= -tol && p <= length_m + tol)) throw ModelError(fmt::format("uniform beam: pin at {} is off the beam", p));
    p = std::clamp(p, 0.0, length_m);
    if (p < tol) p = 0.0;
    if (p > length_m - tol) p = length_m;
  }
  if (pins_m.size() == 2 && pins_m[1] - pins_m[0] < 1e-3 * length_m)
    throw ModelError("uniform beam: the two pins must be apart by at least 1e-3 L");
  pins_ = pins_m;

  // Spans between the ends and the interior pins.
  std::vector<double> cuts{0.0};
  for (double p : pins_) {
    if (p == 0.0) pinned_start_ = true;
    else if (p == length_m) pinned_end_ = true;
    else cuts.push_back(p);
  }
  cuts.push_back(length_m);
  for (std::size_t j = 0; j + 1 < cuts.size(); ++j) spans_.push_back({cuts[j], cuts[j + 1] - cuts[j]});

  // Eigenvalues: sign changes of the determinant on a grid of beta L, refined by bisection.
  // The k-th eigenvalue with two pins lies below the (k+2)-th free-free one, about
  // (k + 2.5) pi / L; scanning starts above the rigid-body double root at zero.
  const double step = 0.02 / length_m;
  double lo = 0.5 / length_m;
  double dlo = determinant(lo);
  while (static_cast<int>(beta_.size()) < n_modes) {
    const double hi = lo + step;
    const double dhi = determinant(hi);
    if (dhi == 0.0 || (dhi < 0.0) != (dlo < 0.0)) {
      beta_.push_back(dhi == 0.0 ? hi : bisect([this](double b) { return determinant(b); }, lo, hi));
    }
    lo = hi;
    dlo = dhi;
    if (lo * length_m > (n_modes + 6) * kPi) throw ModelError("uniform beam: eigenvalue search failed");
  }

  // Shapes: null vector of the matching matrix, normalised to integral phi^2 = L.
  const GaussRule g = gauss_legendre(10);
  for (std::size_t k = 0; k < beta_.size(); ++k) {
    const Eigen::MatrixXd A = matching_matrix(beta_[k]);
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
    coefficients_.push_back(svd.matrixV().col(A.cols() - 1));
    double integral = 0.0;
    for (std::size_t j = 0; j < spans_.size(); ++j) {
      const Span& sp = spans_[j];
      const int panels = std::max(2, static_cast<int>(std::ceil(beta_[k] * sp.length)));
      const double h = sp.length / panels;
      for (int p = 0; p < panels; ++p) {
        for (std::size_t i = 0; i < g.nodes.size(); ++i) {
          const double s = sp.start + h * (p + 0.5 * (g.nodes[i] + 1.0));
          const double v = shape(static_cast<int>(k), s, 0);
          integral += 0.5 * h * g.weights[i] * v * v;
        }
      }
    }
    double scale = std::sqrt(length_ / integral);
    const double sign_ref = pins_.empty() ? shape(static_cast<int>(k), 0.0, 0) : shape(static_cast<int>(k), pins_[0], 1);
    if (sign_ref < 0.0) scale = -scale;
    coefficients_.back() *= scale;
  }
}

Eigen::MatrixXd UniformBeamModes::matching_matrix(double beta) const {
  const int S = static_cast<int>(spans_.size());
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(4 * S, 4 * S);
  int row = 0;
  auto put = [&](int span, double s, int d, double sign) {
    A.block<1, 4>(row, 4 * span) += sign * basis_row(beta, spans_[static_cast<std::size_t>(span)].length, s, d).transpose();
  };
  // Aft end: pinned (phi = phi'' = 0) or free (phi'' = phi''' = 0).
  for (int d : pinned_start_ ? std::array{0, 2} : std::array{2, 3}) {
    put(0, 0.0, d, 1.0);
    ++row;
  }
  // Interior pins: zero displacement on both sides, continuous slope and moment.
  for (int j = 0; j + 1 < S; ++j) {
    const double len = spans_[static_cast<std::size_t>(j)].length;
    put(j, len, 0, 1.0);
    ++row;
    put(j + 1, 0.0, 0, 1.0);
    ++row;
    for (int d : {1, 2}) {
      put(j, len, d, 1.0);
      put(j + 1, 0.0, d, -1.0);
      ++row;
    }
  }
  const double len = spans_.back().length;
  for (int d : pinned_end_ ? std::array{0, 2} : std::array{2, 3}) {
    put(S - 1, len, d, 1.0);
    ++row;
  }
  return A;
}

double UniformBeamModes::determinant(double beta) const { return matching_matrix(beta).partialPivLu().determinant(); }

double UniformBeamModes::shape(int k, double xi, int deriv) const {
  xi = std::clamp(xi, 0.0, length_);
  std::size_t j = 0;
  while (j + 1 < spans_.size() && xi > spans_[j].start + spans_[j].length) ++j;
  const double b = beta_[static_cast<std::size_t>(k)];
  const Eigen::Vector4d row = basis_row(b, spans_[j].length, xi - spans_[j].start, deriv);
  return std::pow(b, deriv) * row.dot(coefficients_[static_cast<std::size_t>(k)].segment<4>(4 * static_cast<int>(j)));
}

int UniformBeamModes::rigid_count() const { return 2 - static_cast<int>(pins_.size()); }

double UniformBeamModes::rigid_shape(int r, double xi, int deriv) const {
  if (r < 0 || r >= rigid_count()) throw ModelError(fmt::format("uniform beam: no rigid mode {}", r));
  if (pins_.empty()) {
    if (r == 0) return deriv == 0 ? 1.0 : 0.0;
    const double c = std::sqrt(3.0) * 2.0 / length_;
    return deriv == 0 ? c * (xi - 0.5 * length_) : deriv == 1 ? c : 0.0;
  }
  const double p = pins_[0];
  const double c = std::sqrt(3.0 * length_ / (std::pow(length_ - p, 3) + std::pow(p, 3)));
  return deriv == 0 ? c * (xi - p) : deriv == 1 ? c : 0.0;
}

}  // namespace lever
