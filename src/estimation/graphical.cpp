// The automatic graphical method (graphical.hpp; docs/fitting.md, "Graphical method").
#include "lever/estimation/graphical.hpp"

#include <cmath>
#include <complex>

#include <Eigen/Dense>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include "lever/errors.hpp"

namespace lever {

namespace {
using Complex = std::complex<double>;

constexpr int kMeanTerms = 3;  // a + b t + c t^2 per channel
constexpr int kReadings = 8;

/// Inertial-frame exponents of the complex nose angle Theta_n + i Psi_n: the bending modes
/// (body-axis eigenvalue + i Omega1) and the spin-synchronous misalignment wobble i Omega1.
std::vector<Complex> oscillation_exponents(const TwoBodyModel& model) {
  const double spin = model.rocket().spin_rate_rad_s;
  std::vector<Complex> out;
  for (const Mode& m : model.modes()) {
    if (m.kind == "bending") out.push_back(m.eigenvalue + Complex(0.0, spin));
  }
  out.emplace_back(0.0, spin);
  return out;
}


/// The curve fit's design matrix (rows: pitch then yaw): a + b t + c t^2 per channel and, per
/// exponent, the amplitude A = u + i v of e^{lambda t} (pitch row Re(A e), yaw row Im(A e)).
Eigen::MatrixXd curve_design(const FitSamples& samples, const std::vector<Complex>& lambda, Eigen::VectorXd& y) {
  const int np = static_cast<int>(samples.pitch.size());
  const int N = np + static_cast<int>(samples.yaw.size());
  const int ncols = 2 * kMeanTerms + 2 * static_cast<int>(lambda.size());
  y.resize(N);
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(N, ncols);
  for (int i = 0; i < N; ++i) {
    const bool pitch = i < np;
    const auto k = static_cast<std::size_t>(pitch ? i : i - np);
    const double t = pitch ? samples.pitch.t_s[k] : samples.yaw.t_s[k];
    y(i) = pitch ? samples.pitch.value_mrad[k] : samples.yaw.value_mrad[k];
    const int off = pitch ? 0 : kMeanTerms;
    X(i, off) = 1.0;
    X(i, off + 1) = t;
    X(i, off + 2) = t * t;
    for (std::size_t m = 0; m < lambda.size(); ++m) {
      const Complex e = std::exp(lambda[m] * t);
      const auto c = static_cast<Eigen::Index>(2 * kMeanTerms + 2 * m);
      if (pitch) {
        X(i, c) = e.real();
        X(i, c + 1) = -e.imag();
      } else {
        X(i, c) = e.imag();
        X(i, c + 1) = e.real();
      }
    }
  }
  return X;
}

/// The EOG angle and rate readings read off the fitted curve (operator on the features).
Eigen::MatrixXd curve_eog_reading(const std::vector<Complex>& lambda, int ncols) {
  Eigen::MatrixXd Re = Eigen::MatrixXd::Zero(4, ncols);
  Re(0, 0) = 1.0;
  Re(1, kMeanTerms) = 1.0;
  Re(2, 1) = 1.0;
  Re(3, kMeanTerms + 1) = 1.0;
  for (std::size_t m = 0; m < lambda.size(); ++m) {
    const auto c = static_cast<Eigen::Index>(2 * kMeanTerms + 2 * m);
    const Complex l = lambda[m];
    Re(0, c) += 1.0;  // A at t = 0
    Re(1, c + 1) += 1.0;
    Re(2, c) += l.real();  // lambda A = (lr u - li v) + i (li u + lr v)
    Re(2, c + 1) -= l.imag();
    Re(3, c) += l.imag();
    Re(3, c + 1) += l.real();
  }
  return Re;
}

/// The EOG angle and rate readings of a straight line through each channel's first samples
/// (rows 0-3 of the reading operator; the rest stay zero).
void line_eog_reading(const FitSamples& samples, const GraphicalOptions& options, Eigen::MatrixXd& Rd,
                      std::vector<std::string>& warnings) {
  const int np = static_cast<int>(samples.pitch.size());
  for (int ch = 0; ch < 2; ++ch) {
    const ChannelSamples& c = ch == 0 ? samples.pitch : samples.yaw;
    const int off = ch == 0 ? 0 : np;
    int n = 0;
    while (n < static_cast<int>(c.size()) && c.t_s[static_cast<std::size_t>(n)] * 1000.0 <= options.eog_window_ms) ++n;
    if (n < 2) {
      n = 2;
      warnings.push_back(fmt::format("{} has fewer than 2 samples in the first {} ms: the EOG line uses "
                                     "its first 2 samples (to {:.1f} ms)",
                                     ch == 0 ? "pitch" : "yaw", options.eog_window_ms, c.t_s[1] * 1000.0));
    }
    Eigen::MatrixXd B(n, 2);
    for (int i = 0; i < n; ++i) {
      B(i, 0) = 1.0;
      B(i, 1) = c.t_s[static_cast<std::size_t>(i)];
    }
    const Eigen::MatrixXd P = B.colPivHouseholderQr().solve(Eigen::MatrixXd::Identity(n, n));
    Rd.block(ch, off, 1, n) = P.row(0);
    Rd.block(2 + ch, off, 1, n) = P.row(1);
  }
}

/// Generalised least squares of the readings r (covariance C, M = readings per unit
/// parameter) on the free parameters; fixed ones keep their values.
void solve_readings(const Eigen::VectorXd& r, const Eigen::MatrixXd& M, const Eigen::MatrixXd& C,
                    const GraphicalOptions& options, GraphicalResult& res) {
  std::vector<int> free;
  Eigen::VectorXd rhs = r;
  for (int j = 0; j < kNumParams; ++j) {
    const auto& fx = options.fixed[static_cast<std::size_t>(j)];
    res.fixed[static_cast<std::size_t>(j)] = fx.has_value();
    if (fx) {
      res.value(j) = *fx;
      rhs -= M.col(j) * *fx;
    } else {
      free.push_back(j);
    }
  }
  const auto nf = static_cast<Eigen::Index>(free.size());
  if (nf == 0) return;
  Eigen::MatrixXd Mf(kReadings, nf);
  for (Eigen::Index k = 0; k < nf; ++k) Mf.col(k) = M.col(free[static_cast<std::size_t>(k)]);
  const Eigen::LLT<Eigen::MatrixXd> llt(C);
  if (llt.info() != Eigen::Success) throw FitError("graphical method: the readings' covariance is singular");
  const Eigen::MatrixXd Wm = llt.matrixL().solve(Mf);  // whitened
  const Eigen::VectorXd wr = llt.matrixL().solve(rhs);
  const Eigen::VectorXd scale = Wm.colwise().norm().cwiseInverse().transpose();
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(Wm * scale.asDiagonal(), Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd& sv = svd.singularValues();
  if (!(sv(nf - 1) > 1e-9 * sv(0))) {
    std::vector<std::string> involved;
    const Eigen::VectorXd v = svd.matrixV().col(nf - 1);
    for (Eigen::Index k = 0; k < nf; ++k) {
      if (std::abs(v(k)) > 0.1) involved.push_back(param_names()[static_cast<std::size_t>(free[static_cast<std::size_t>(k)])]);
    }
    throw FitError(fmt::format("graphical method: the readings cannot separate {}", fmt::join(involved, ", ")));
  }
  const Eigen::VectorXd pf = scale.asDiagonal() * svd.solve(wr);
  // (Wm' Wm)^-1 from the SVD already at hand, S V diag(1/s^2) V' S: symmetric by construction
  // (a general inverse of the normal matrix is not, at condition ~1e17: the numeric fuzzer's
  // crash-f015f023, readings from samples 1 us apart).
  const Eigen::MatrixXd VS = scale.asDiagonal() * svd.matrixV();
  const Eigen::MatrixXd cov_f = VS * sv.cwiseAbs2().cwiseInverse().asDiagonal() * VS.transpose();
  for (Eigen::Index a = 0; a < nf; ++a) {
    const int ja = free[static_cast<std::size_t>(a)];
    res.value(ja) = pf(a);
    for (Eigen::Index b = 0; b < nf; ++b) res.covariance(ja, free[static_cast<std::size_t>(b)]) = cov_f(a, b);
  }
  for (int j = 0; j < kNumParams; ++j) res.sigma(j) = std::sqrt(std::max(0.0, res.covariance(j, j)));
}

}  // namespace

GraphicalResult graphical(const TwoBodyModel& model, const FitSamples& samples, const GraphicalOptions& options) {
  GraphicalResult res;
  res.eog_reading = options.eog_reading;
  const int np = static_cast<int>(samples.pitch.size());
  const int ny = static_cast<int>(samples.yaw.size());
  const int N = np + ny;
  res.n_samples = N;
  if (np < kMeanTerms + 1 || ny < kMeanTerms + 1) {
    throw FitError(fmt::format("graphical method: each channel needs at least {} samples for its mean curve "
                               "(pitch has {}, yaw {})",
                               kMeanTerms + 1, np, ny));
  }
  const std::vector<Complex> lambda = oscillation_exponents(model);
  const int ncols = 2 * kMeanTerms + 2 * static_cast<int>(lambda.size());
  res.n_curve_terms = ncols;
  if (N <= ncols) {
    throw FitError(fmt::format("graphical method: {} samples for {} curve terms (need more samples)", N, ncols));
  }

  // Data, influence matrix and the curve fit (rows: pitch then yaw).
  Eigen::VectorXd y;
  const Eigen::MatrixXd H = stacked_influence(model, samples);
  const Eigen::MatrixXd X = curve_design(samples, lambda, y);
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(X);
  if (qr.rank() < ncols) {
    throw FitError("graphical method: the sampling cannot separate the mean curve from the bending oscillation");
  }
  const Eigen::MatrixXd Ef = qr.solve(Eigen::MatrixXd::Identity(N, N));  // features = Ef y
  const Eigen::VectorXd f = Ef * y;
  const Eigen::VectorXd curve_residual = y - X * f;
  res.curve_rms_mrad = std::sqrt(curve_residual.squaredNorm() / N);
  res.noise_mrad = std::sqrt(curve_residual.squaredNorm() / (N - ncols));

  // Reading operator Rd (8 x N): rows pitch/yaw angle at EOG, pitch/yaw rate at EOG, mean
  // rates b, mean accelerations 2c.
  Eigen::MatrixXd Rd = Eigen::MatrixXd::Zero(kReadings, N);
  if (options.eog_reading == EogReading::kCurve) {
    Rd.topRows(4) = curve_eog_reading(lambda, ncols) * Ef;
  } else {
    line_eog_reading(samples, options, Rd, res.warnings);
  }
  Rd.row(4) = Ef.row(1);
  Rd.row(5) = Ef.row(kMeanTerms + 1);
  Rd.row(6) = 2.0 * Ef.row(2);
  Rd.row(7) = 2.0 * Ef.row(kMeanTerms + 2);

  const Eigen::VectorXd r = Rd * y;
  const Eigen::MatrixXd M = Rd * H;  // readings per unit parameter (display units)
  const double s2 = res.noise_mrad * res.noise_mrad;
  const Eigen::MatrixXd C = s2 * Rd * Rd.transpose();
  static const std::array<const char*, kReadings> names = {
      "pitch_angle_eog", "yaw_angle_eog", "pitch_rate_eog", "yaw_rate_eog",
      "pitch_mean_rate", "yaw_mean_rate", "pitch_mean_accel", "yaw_mean_accel"};
  static const std::array<const char*, kReadings> units = {"mrad",   "mrad",   "mrad/s",   "mrad/s",
                                                           "mrad/s", "mrad/s", "mrad/s^2", "mrad/s^2"};
  for (int k = 0; k < kReadings; ++k) {
    res.readings.push_back({names[static_cast<std::size_t>(k)], units[static_cast<std::size_t>(k)], r(k),
                            std::sqrt(std::max(0.0, C(k, k)))});
  }

  solve_readings(r, M, C, options, res);
  return res;
}

}  // namespace lever
