// The one statistics module (stats.hpp; definitions in docs/fitting.md §2).
#include "lever/estimation/stats.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <cstdint>
#include <cstddef>
#include <limits>
#include <numbers>
#include <vector>

#include <boost/math/distributions/chi_squared.hpp>
#include <boost/math/distributions/fisher_f.hpp>
#include <boost/math/distributions/normal.hpp>
#include <boost/math/distributions/students_t.hpp>
#include <boost/math/quadrature/gauss.hpp>
#include <boost/math/special_functions/gamma.hpp>
#include <boost/math/tools/roots.hpp>
#include <Eigen/Eigenvalues>
#include <unsupported/Eigen/FFT>

namespace lever::stats {

namespace {
// Below this many multiply-adds the direct sums are cheaper than three FFTs (and keep the
// short records' numbers bit for bit as they were before the FFT path existed).
constexpr double kDirectWork = 1 << 20;

std::size_t fft_size(std::size_t at_least) {
  std::size_t m = 1;
  while (m < at_least) m <<= 1;
  return m;
}
}  // namespace

double chi2_sf(double q, double dof) {
  if (!(dof > 0.0)) return 1.0;
  if (!(q > 0.0)) return 1.0;
  // In double: Boost's default promotes to long double, 2-3 us a call for digits beyond the
  // 1e-15 that a p-value needs.
  using Double = boost::math::policies::policy<boost::math::policies::promote_double<false>>;
  return boost::math::gamma_q(0.5 * dof, 0.5 * q, Double());
}

double chi2_upper_quantile(double tail, double dof) {
  return boost::math::quantile(boost::math::complement(boost::math::chi_squared_distribution<double>(dof), tail));
}

double chi2_equivalent_of_f(double q, double dof, double denominator_dof) {
  if (!(q > 0.0) || !(dof > 0.0) || !std::isfinite(denominator_dof) || !(denominator_dof > 0.0)) return q;
  const double tail = boost::math::cdf(boost::math::complement(boost::math::fisher_f_distribution<double>(dof, denominator_dof), q / dof));
  // Beyond double's range of tails the F and chi-square scales no longer matter: the term is
  // far past any level a test uses.
  if (!(tail > 1e-300)) return q;
  return boost::math::quantile(boost::math::complement(boost::math::chi_squared_distribution<double>(dof), tail));
}

double t95(int dof) {
  if (dof <= 0) return kNormal95;
  // Boost's quantile works in long double (5-7 us a call, a twentieth of a GEM 8 fit), and a
  // batch asks for the same few dof again and again: remembered per thread, the same bits.
  constexpr int kCached = 512;
  thread_local std::array<double, kCached> cache{};  // 0: not computed yet (t95 > 1.9)
  double* slot = dof < kCached ? &cache[static_cast<std::size_t>(dof)] : nullptr;
  if (slot != nullptr && *slot != 0.0) return *slot;
  const boost::math::students_t dist(static_cast<double>(dof));
  const double t = boost::math::quantile(boost::math::complement(dist, 0.025));
  if (slot != nullptr) *slot = t;
  return t;
}

std::vector<double> autocorrelation(std::span<const double> u, int kmax, double* r0_out) {
  const std::size_t n = u.size();
  const auto lags = static_cast<std::size_t>(std::max(kmax, 0));
  std::vector<double> r(lags + 1, 0.0);
  if (n == 0) {
    if (r0_out) *r0_out = 0.0;
    return r;
  }
  if (static_cast<double>(n) * static_cast<double>(lags + 1) <= kDirectWork) {
    for (std::size_t k = 0; k <= lags; ++k) {
      double s = 0.0;
      for (std::size_t i = 0; i + k < n; ++i) s += u[i] * u[i + k];
      r[k] = s / static_cast<double>(n);
    }
  } else {
    // Wiener-Khinchin on a zero-padded copy: padding to n + kmax keeps the circular
    // correlation free of wrap-around for every lag that is kept.
    const std::size_t m = fft_size(n + lags);
    std::vector<double> padded(m, 0.0);
    std::copy(u.begin(), u.end(), padded.begin());
    Eigen::FFT<double> fft;
    std::vector<std::complex<double>> spectrum;
    fft.fwd(spectrum, padded);
    for (auto& c : spectrum) c = std::norm(c);
    std::vector<double> circular;
    fft.inv(circular, spectrum);
    for (std::size_t k = 0; k <= lags && k < n; ++k) r[k] = circular[k] / static_cast<double>(n);
  }
  const double r0 = r[0];
  if (r0_out) *r0_out = r0;
  if (r0 > 0.0) {
    for (double& x : r) x /= r0;
  }
  return r;
}

double white_band(std::size_t n, double confidence) {
  if (n == 0) return 0.0;
  // The 95% quantile is the named constant, so that this band and the fit's choice of
  // coloured lags agree to the bit.
  const double z = confidence == 0.95
                       ? kNormal95
                       : boost::math::quantile(boost::math::complement(boost::math::normal(), 0.5 * (1.0 - confidence)));
  return z / std::sqrt(static_cast<double>(n));
}

int AutocorrelationBand::lags_outside() const {
  int out = 0;
  for (std::size_t k = 1; k < rho.size(); ++k) out += std::abs(rho[k]) > band ? 1 : 0;
  return out;
}

AutocorrelationBand autocorrelation_band(std::span<const double> u, int lags, double confidence) {
  AutocorrelationBand a;
  a.n = u.size();
  a.confidence = confidence;
  a.band = white_band(u.size(), confidence);
  if (u.empty()) return a;
  a.rho = autocorrelation(u, std::min(lags, static_cast<int>(std::min<std::size_t>(u.size() - 1, 1u << 30))));
  return a;
}

int ljung_box_lags(std::size_t n) {
  if (n < 8) return 0;
  const auto n_int = static_cast<int>(std::min<std::size_t>(n, 1u << 30));
  return std::min(n_int - 1, std::max(1, n_int / 4));
}

LjungBox ljung_box(std::span<const double> rho, std::size_t n, int lags) {
  LjungBox out;
  if (lags <= 0 || n < 2 || rho.size() <= static_cast<std::size_t>(lags)) return out;
  const auto nd = static_cast<double>(n);
  double q = 0.0;
  for (int k = 1; k <= lags; ++k) q += rho[static_cast<std::size_t>(k)] * rho[static_cast<std::size_t>(k)] / (nd - k);
  out.q = nd * (nd + 2.0) * q;
  out.lags = lags;
  out.p = chi2_sf(out.q, lags);
  return out;
}

LjungBox ljung_box(std::span<const double> u) {
  const int h = ljung_box_lags(u.size());
  if (h == 0) return {};
  const std::vector<double> rho = autocorrelation(u, h);
  return ljung_box(rho, u.size(), h);
}

Eigen::MatrixXd correlation(const Eigen::MatrixXd& covariance, CorrelationRounding rounding) {
  const Eigen::Index p = covariance.rows();
  Eigen::MatrixXd c = Eigen::MatrixXd::Identity(p, p);
  const Eigen::VectorXd sigma = covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
  for (Eigen::Index a = 0; a < p; ++a) {
    for (Eigen::Index b = 0; b < p; ++b) {
      if (a == b && rounding != CorrelationRounding::kPlan) continue;
      const double d = rounding == CorrelationRounding::kJointRoot ? std::sqrt(covariance(a, a) * covariance(b, b))
                                                                   : sigma(a) * sigma(b);
      c(a, b) = d > 0.0 ? covariance(a, b) / d : 0.0;
    }
  }
  return c;
}

Eigen::VectorXd toeplitz_times(std::span<const double> r, const Eigen::Ref<const Eigen::VectorXd>& x) {
  const auto n = static_cast<std::size_t>(x.size());
  Eigen::VectorXd y = Eigen::VectorXd::Zero(x.size());
  if (n == 0 || r.empty()) return y;
  const std::size_t L = std::min(r.size(), n);  // lags 0..L-1 (a lag >= n never meets a pair)
  if (static_cast<double>(n) * static_cast<double>(2 * L - 1) <= kDirectWork) {
    for (std::size_t i = 0; i < n; ++i) {
      double s = r[0] * x(static_cast<Eigen::Index>(i));
      for (std::size_t k = 1; k < L; ++k) {
        if (i >= k) s += r[k] * x(static_cast<Eigen::Index>(i - k));
        if (i + k < n) s += r[k] * x(static_cast<Eigen::Index>(i + k));
      }
      y(static_cast<Eigen::Index>(i)) = s;
    }
    return y;
  }
  // Linear convolution with the symmetric kernel r(L-1..1, 0, 1..L-1) by FFT, padded so that
  // nothing wraps; y_i is the convolution at i + L - 1.
  const std::size_t m = fft_size(n + 2 * L - 2);
  std::vector<double> a(m, 0.0), b(m, 0.0);
  for (std::size_t i = 0; i < n; ++i) a[i] = x(static_cast<Eigen::Index>(i));
  for (std::size_t k = 0; k < L; ++k) {
    b[L - 1 - k] = r[k];
    b[L - 1 + k] = r[k];
  }
  Eigen::FFT<double> fft;
  std::vector<std::complex<double>> fa, fb;
  fft.fwd(fa, a);
  fft.fwd(fb, b);
  for (std::size_t k = 0; k < fa.size(); ++k) fa[k] *= fb[k];
  std::vector<double> conv;
  fft.inv(conv, fa);
  for (std::size_t i = 0; i < n; ++i) y(static_cast<Eigen::Index>(i)) = conv[i + L - 1];
  return y;
}

Eigen::MatrixXd toeplitz_quadratic_forms(std::span<const double> r, const Eigen::Ref<const Eigen::MatrixXd>& X) {
  const auto n = static_cast<std::size_t>(X.rows());
  const Eigen::Index p = X.cols();
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(p, p);
  if (n == 0 || r.empty() || p == 0) return out;
  const std::size_t L = std::min(r.size(), n);
  if (static_cast<double>(n) * static_cast<double>(2 * L - 1) <= kDirectWork) {
    Eigen::MatrixXd TX(X.rows(), p);
    for (Eigen::Index c = 0; c < p; ++c) TX.col(c) = toeplitz_times(r, X.col(c));
    out.noalias() = X.transpose() * TX;
    return out;
  }
  // Circular correlation over m >= n + L - 1 points equals the banded sum for every pair
  // i, j < n (a lag |i - j| >= L never lands on the kernel's support 0..L-1, m-L+1..m-1).
  // The kernel is real and symmetric, so its transform K is real; the columns are real, so
  // the half spectrum carries everything: f = 0 and m/2 once, the others twice.
  const std::size_t m = fft_size(n + L - 1);
  Eigen::FFT<double> fft;  // one plan for all p + 1 transforms of length m
  fft.SetFlag(Eigen::FFT<double>::HalfSpectrum);
  std::vector<double> buffer(m, 0.0);
  buffer[0] = r[0];
  for (std::size_t k = 1; k < L; ++k) buffer[k] = buffer[m - k] = r[k];
  std::vector<std::complex<double>> kernel;
  fft.fwd(kernel, buffer);
  const std::size_t half = m / 2 + 1;
  std::vector<std::vector<std::complex<double>>> spectra(static_cast<std::size_t>(p));
  for (Eigen::Index c = 0; c < p; ++c) {
    std::fill(buffer.begin(), buffer.end(), 0.0);
    for (std::size_t i = 0; i < n; ++i) buffer[i] = X(static_cast<Eigen::Index>(i), c);
    fft.fwd(spectra[static_cast<std::size_t>(c)], buffer);
  }
  for (Eigen::Index a = 0; a < p; ++a) {
    const auto& xa = spectra[static_cast<std::size_t>(a)];
    for (Eigen::Index b = a; b < p; ++b) {
      const auto& xb = spectra[static_cast<std::size_t>(b)];
      double s = 0.0;
      for (std::size_t f = 1; f + 1 < half; ++f) s += kernel[f].real() * (xa[f].real() * xb[f].real() + xa[f].imag() * xb[f].imag());
      s *= 2.0;
      s += kernel[0].real() * xa[0].real() * xb[0].real();
      s += kernel[half - 1].real() * (xa[half - 1].real() * xb[half - 1].real() + xa[half - 1].imag() * xb[half - 1].imag());
      out(a, b) = out(b, a) = s / static_cast<double>(m);
    }
  }
  return out;
}

ColouredLags coloured_lags(std::span<const double> residual) {
  ColouredLags out;
  const auto n = static_cast<int>(residual.size());
  if (n == 0) return out;
  const int kmax = std::min(n - 1, std::max(1, n / 4));
  out.acf = autocorrelation(residual, kmax, &out.r0);
  const double band = white_band(residual.size());
  for (int k = 1; k <= kmax && n >= 8; ++k)
    if (std::abs(out.acf[static_cast<std::size_t>(k)]) > band) out.lags = k;
  return out;
}

std::vector<double> lag_covariances(const ColouredLags& lags, double dof_factor, bool bartlett) {
  const int K = lags.lags;
  std::vector<double> R(static_cast<std::size_t>(K + 1), 0.0);
  if (lags.acf.empty()) return R;
  for (int k = 0; k <= K; ++k) {
    const double weight = bartlett ? 1.0 - k / (K + 1.0) : 1.0;
    R[static_cast<std::size_t>(k)] = weight * lags.r0 * dof_factor * lags.acf[static_cast<std::size_t>(k)];
  }
  return R;
}

double bartlett_inflation(const ColouredLags& lags) {
  double kappa = 1.0;
  for (int k = 1; k <= lags.lags; ++k) kappa += 2.0 * (1.0 - k / (lags.lags + 1.0)) * lags.acf[static_cast<std::size_t>(k)];
  return kappa;
}

double median_abs(std::span<const double> x) {
  if (x.empty()) return 0.0;
  std::vector<double> a(x.size());
  std::transform(x.begin(), x.end(), a.begin(), [](double v) { return std::abs(v); });
  const auto mid = a.begin() + static_cast<std::ptrdiff_t>(a.size() / 2);
  std::nth_element(a.begin(), mid, a.end());
  double m = *mid;
  if (a.size() % 2 == 0) m = 0.5 * (m + *std::max_element(a.begin(), mid));
  return m;
}

double mad_sigma(std::span<const double> x) { return kMadToSigma * median_abs(x); }

double rms(std::span<const double> x) {
  if (x.empty()) return 0.0;
  double s = 0.0;
  for (double v : x) s += v * v;
  return std::sqrt(s / static_cast<double>(x.size()));
}

double least_squares_slope(std::span<const double> t, std::span<const double> x) {
  const std::size_t n = std::min(t.size(), x.size());
  if (n < 2) return 0.0;
  const auto count = static_cast<double>(n);
  double tm = 0.0, xm = 0.0;
  for (std::size_t i = 0; i < n; ++i) tm += t[i];
  for (std::size_t i = 0; i < n; ++i) xm += x[i];
  tm /= count;
  xm /= count;
  double stt = 0.0, stx = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    stt += (t[i] - tm) * (t[i] - tm);
    stx += (t[i] - tm) * (x[i] - xm);
  }
  return stt > 0.0 ? stx / stt : 0.0;
}

namespace {

// P(|Y| <= h) for Y ~ N(m, s^2), from the tail nearer to the interval so that a probability
// near 0 or 1 keeps its digits.
double centred_interval_probability(double m, double s, double h) {
  if (!(h > 0.0)) return 0.0;
  if (!(s > 0.0)) return std::abs(m) < h ? 1.0 : 0.0;
  const double a = (-h - m) / s, b = (h - m) / s;
  const auto upper = [](double z) { return 0.5 * std::erfc(z / std::numbers::sqrt2); };  // 1 - Phi(z)
  if (a > 0.0) return upper(a) - upper(b);
  if (b < 0.0) return upper(-b) - upper(-a);
  return 1.0 - upper(b) - upper(-a);
}

// The covariance's principal axes, the narrower first, and their standard deviations.
struct Axes {
  Eigen::Vector2d narrow, wide;
  double s_narrow = 0.0, s_wide = 0.0;
};

Axes principal_axes(const Eigen::Matrix2d& covariance) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(0.5 * (covariance + covariance.transpose()));
  Axes a;
  a.narrow = es.eigenvectors().col(0);
  a.wide = es.eigenvectors().col(1);
  a.s_narrow = std::sqrt(std::max(0.0, es.eigenvalues()(0)));
  a.s_wide = std::sqrt(std::max(0.0, es.eigenvalues()(1)));
  return a;
}

// The disk probability with the mean given in the principal axes (m_n along the narrow one).
double disk_probability_axes(double m_n, double m_w, double s_n, double s_w, double r) {
  if (!(r > 0.0)) return 0.0;
  if (!(s_n > 0.0)) return std::abs(m_n) < r ? centred_interval_probability(m_w, s_w, std::sqrt(r * r - m_n * m_n)) : 0.0;
  // x = r sin(theta) along the narrow axis: the chord's half-length is r cos(theta), smooth in
  // theta at the disk's rim where it is not in x. Beyond 9 sigma the density adds below 1e-18.
  constexpr double kWindow = 9.0;
  const double x0 = std::max(-r, m_n - kWindow * s_n), x1 = std::min(r, m_n + kWindow * s_n);
  if (!(x1 > x0)) return 0.0;
  const double th0 = std::asin(std::clamp(x0 / r, -1.0, 1.0)), th1 = std::asin(std::clamp(x1 / r, -1.0, 1.0));
  const double norm = 1.0 / (s_n * std::sqrt(2.0 * std::numbers::pi));
  const auto integrand = [&](double th) {
    const double x = r * std::sin(th), h = r * std::cos(th);
    const double z = (x - m_n) / s_n;
    return norm * std::exp(-0.5 * z * z) * h * centred_interval_probability(m_w, s_w, h);
  };
  using Gauss = boost::math::quadrature::gauss<double, 30>;
  const double mid = 0.5 * (th0 + th1);
  const double p = Gauss::integrate(integrand, th0, mid) + Gauss::integrate(integrand, mid, th1);
  return std::clamp(p, 0.0, 1.0);
}

// The directions of the true vector over which the magnitude's distribution is searched, as
// angles from the narrow axis: the distribution is symmetric about both principal axes, so a
// quarter turn holds every value.
constexpr int kDirections = 7;

MagnitudeCdf magnitude_cdf_axes(double t, double rho, const Axes& a) {
  // At rho = 0, or for an isotropic covariance, one direction holds them all.
  if (!(rho > 0.0) || !(a.s_wide - a.s_narrow > 1e-12 * a.s_wide)) {
    const double p = disk_probability_axes(rho, 0.0, a.s_narrow, a.s_wide, t);
    return {p, p};
  }
  MagnitudeCdf out{1.0, 0.0};
  for (int k = 0; k < kDirections; ++k) {
    const double phi = 0.5 * std::numbers::pi * k / (kDirections - 1);
    const double p = disk_probability_axes(rho * std::cos(phi), rho * std::sin(phi), a.s_narrow, a.s_wide, t);
    out.low = std::min(out.low, p);
    out.high = std::max(out.high, p);
  }
  return out;
}

// One estimate prepared for the searches over the true magnitude.
struct Prepared {
  double t = 0.0;       // |w_hat|
  double weight = 0.0;  // normalised
  double s2 = 0.0;      // tr C / 2
  Axes axes;
};

std::vector<Prepared> prepare(std::span<const PlanarEstimate> estimates) {
  std::vector<Prepared> out;
  double sum = 0.0;
  for (const PlanarEstimate& e : estimates)
    if (e.weight > 0.0) sum += e.weight;
  for (const PlanarEstimate& e : estimates) {
    if (!(e.weight > 0.0)) continue;
    out.push_back({e.value.norm(), e.weight / sum, 0.5 * std::max(0.0, e.covariance.trace()), principal_axes(e.covariance)});
  }
  return out;
}

// The lower tail the interval leaves at a true magnitude rho: none at 0 (where |w_hat| cannot
// be too small), half the miss once rho is resolved.
double lower_tail(double alpha, double rho, double s2) {
  if (!(rho > 0.0)) return 0.0;
  if (!(s2 > 0.0)) return 0.5 * alpha;
  return 0.5 * alpha * -std::expm1(-rho * rho / (2.0 * s2));
}

// The root of a function that falls from f(lo) > 0 to f(hi) < 0.
template <class F>
double falling_root(F f, double lo, double hi) {
  std::uintmax_t iterations = 200;
  const auto r = boost::math::tools::toms748_solve(f, lo, hi, boost::math::tools::eps_tolerance<double>(40), iterations);
  return 0.5 * (r.first + r.second);
}

}  // namespace

double disk_probability(const Eigen::Vector2d& mean, const Eigen::Matrix2d& covariance, double radius) {
  const Axes a = principal_axes(covariance);
  return disk_probability_axes(a.narrow.dot(mean), a.wide.dot(mean), a.s_narrow, a.s_wide, radius);
}

MagnitudeCdf magnitude_cdf(double t, double rho, const Eigen::Matrix2d& covariance) {
  return magnitude_cdf_axes(t, rho, principal_axes(covariance));
}

double exceedance_probability(std::span<const PlanarEstimate> estimates, double goal) {
  const std::vector<Prepared> es = prepare(estimates);
  if (es.empty()) return std::numeric_limits<double>::quiet_NaN();  // no estimate: nothing is decided
  double p = 0.0;
  for (const Prepared& e : es) {
    const MagnitudeCdf c = magnitude_cdf_axes(e.t, goal, e.axes);
    p += e.weight * (c.low > 0.5 ? c.low : c.high < 0.5 ? c.high : 0.5);
  }
  return std::clamp(p, 0.0, 1.0);
}

MagnitudeInterval magnitude_interval(std::span<const PlanarEstimate> estimates, double level) {
  const std::vector<Prepared> es = prepare(estimates);
  if (es.empty()) return {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()};
  const double alpha = 1.0 - level;
  double top = 0.0;
  for (const Prepared& e : es) top = std::max(top, e.t + 12.0 * e.axes.s_wide);
  if (!(top > 0.0)) return {};
  // Both fall with rho: the most favourable CDF less the lower tail, and the least favourable
  // one less the lower tail and the level.
  const auto upper_test = [&](double rho) {
    double f = 0.0;
    for (const Prepared& e : es) f += e.weight * (magnitude_cdf_axes(e.t, rho, e.axes).high - lower_tail(alpha, rho, e.s2));
    return f;
  };
  const auto lower_test = [&](double rho) {
    double f = -level;
    for (const Prepared& e : es) f += e.weight * (magnitude_cdf_axes(e.t, rho, e.axes).low - lower_tail(alpha, rho, e.s2));
    return f;
  };
  MagnitudeInterval out;
  if (upper_test(0.0) > 0.0 && upper_test(top) < 0.0) out.high = falling_root(upper_test, 0.0, top);
  if (lower_test(0.0) > 0.0 && lower_test(top) < 0.0) out.low = falling_root(lower_test, 0.0, top);
  out.low = std::min(out.low, out.high);
  return out;
}

}  // namespace lever::stats
