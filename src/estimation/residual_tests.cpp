#include "lever/estimation/residual_tests.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>

#include <boost/math/distributions/fisher_f.hpp>
#include <boost/math/distributions/normal.hpp>
#include <boost/math/distributions/students_t.hpp>

#include "lever/estimation/stats.hpp"

namespace lever::residual_tests {

int default_lags(std::size_t n) { return stats::ljung_box_lags(n); }

TestResult ljung_box(std::span<const double> x, int lags) {
  // The fit's definition (stats.hpp), so that diagnose and lever-fit report the same
  // whiteness statistic for the same residuals.
  TestResult r;
  if (lags <= 0 || x.size() <= static_cast<std::size_t>(lags)) return r;
  const std::vector<double> rho = stats::autocorrelation(x, lags);
  const stats::LjungBox lb = stats::ljung_box(rho, x.size(), lags);
  r.statistic = lb.q;
  r.dof = lb.lags;
  r.p_value = lb.p;
  return r;
}

TestResult runs_test(std::span<const double> x) {
  TestResult r;
  double n_pos = 0, n_neg = 0, runs = 0;
  int last = 0;
  for (double v : x) {
    const int sign = v > 0 ? 1 : (v < 0 ? -1 : 0);
    if (sign == 0) continue;
    (sign > 0 ? n_pos : n_neg) += 1;
    if (sign != last) runs += 1;
    last = sign;
  }
  const double n = n_pos + n_neg;
  if (n_pos < 2 || n_neg < 2) return r;
  const double mu = 2.0 * n_pos * n_neg / n + 1.0;
  const double var = (mu - 1.0) * (mu - 2.0) / (n - 1.0);
  if (var <= 0.0) return r;
  r.statistic = (runs - mu) / std::sqrt(var);
  r.dof = n;
  r.p_value = 2.0 * boost::math::cdf(boost::math::complement(boost::math::normal(), std::abs(r.statistic)));
  return r;
}

TestResult trend_test(std::span<const double> t, std::span<const double> x) {
  TestResult r;
  const std::size_t n = std::min(t.size(), x.size());
  if (n < 4) return r;
  const double tm = std::accumulate(t.begin(), t.begin() + static_cast<long>(n), 0.0) / static_cast<double>(n);
  const double xm = std::accumulate(x.begin(), x.begin() + static_cast<long>(n), 0.0) / static_cast<double>(n);
  double stt = 0;
  for (std::size_t i = 0; i < n; ++i) stt += (t[i] - tm) * (t[i] - tm);
  if (stt <= 0.0) return r;
  const double slope = stats::least_squares_slope(t.first(n), x.first(n));
  double rss = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double e = x[i] - xm - slope * (t[i] - tm);
    rss += e * e;
  }
  const double dof = static_cast<double>(n) - 2.0;
  const double se = std::sqrt(rss / dof / stt);
  r.statistic = se > 0 ? slope / se : 0.0;
  r.dof = dof;
  r.p_value = se > 0 ? 2.0 * boost::math::cdf(boost::math::complement(boost::math::students_t(dof),
                                                                       std::abs(r.statistic)))
                     : 1.0;
  return r;
}

std::vector<double> lomb_scargle(std::span<const double> t_s, std::span<const double> x,
                                 std::span<const double> freq_hz) {
  const std::size_t n = std::min(t_s.size(), x.size());
  std::vector<double> power(freq_hz.size(), 0.0);
  if (n < 3) return power;
  const double mean = std::accumulate(x.begin(), x.begin() + static_cast<long>(n), 0.0) / static_cast<double>(n);
  double var = 0;
  for (std::size_t i = 0; i < n; ++i) var += (x[i] - mean) * (x[i] - mean);
  var /= static_cast<double>(n - 1);
  if (var <= 0) return power;
  for (std::size_t f = 0; f < freq_hz.size(); ++f) {
    const double w = 2.0 * std::numbers::pi * freq_hz[f];
    double s2 = 0, c2 = 0;
    for (std::size_t i = 0; i < n; ++i) {
      s2 += std::sin(2 * w * t_s[i]);
      c2 += std::cos(2 * w * t_s[i]);
    }
    const double tau = std::atan2(s2, c2) / (2 * w);
    double yc = 0, ys = 0, cc = 0, ss = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const double c = std::cos(w * (t_s[i] - tau)), s = std::sin(w * (t_s[i] - tau));
      yc += (x[i] - mean) * c;
      ys += (x[i] - mean) * s;
      cc += c * c;
      ss += s * s;
    }
    power[f] = 0.5 * ((cc > 0 ? yc * yc / cc : 0) + (ss > 0 ? ys * ys / ss : 0)) / var;
  }
  return power;
}

std::vector<Peak> periodogram_peaks(std::span<const double> t_s, std::span<const double> x, double f_min_hz,
                                    double f_max_hz, int max_peaks, double min_separation_hz) {
  std::vector<Peak> peaks;
  if (t_s.size() < 6 || !(f_max_hz > f_min_hz)) return peaks;
  const double T = t_s.back() - t_s.front();
  if (!(T > 0)) return peaks;
  const double df = 1.0 / (5.0 * T);
  std::vector<double> freq;
  for (double f = f_min_hz; f <= f_max_hz; f += df) freq.push_back(f);
  const std::vector<double> p = lomb_scargle(t_s, x, freq);
  // Independent frequencies for the false-alarm probability (Horne & Baliunas, roughly the
  // number of samples for uneven sampling over this band).
  const double m_indep = std::max(1.0, std::min(static_cast<double>(t_s.size()), (f_max_hz - f_min_hz) * T));
  std::vector<std::size_t> maxima;
  for (std::size_t i = 1; i + 1 < p.size(); ++i)
    if (p[i] >= p[i - 1] && p[i] >= p[i + 1]) maxima.push_back(i);
  std::sort(maxima.begin(), maxima.end(), [&](std::size_t a, std::size_t b) { return p[a] > p[b]; });
  for (std::size_t i : maxima) {
    if (static_cast<int>(peaks.size()) >= max_peaks) break;
    const bool near = std::any_of(peaks.begin(), peaks.end(), [&](const Peak& q) {
      return std::abs(q.frequency_hz - freq[i]) < min_separation_hz;
    });
    if (near) continue;
    Peak pk;
    pk.frequency_hz = freq[i];
    pk.power = p[i];
    pk.false_alarm = 1.0 - std::pow(1.0 - std::exp(-p[i]), m_indep);
    peaks.push_back(pk);
  }
  return peaks;
}

TestResult f_test(double rss0, double rss1, int p0, int p1, int n) {
  TestResult r;
  const int q = p1 - p0, dof = n - p1;
  if (q <= 0 || dof <= 0 || !(rss1 > 0)) return r;
  r.statistic = std::max(0.0, (rss0 - rss1) / q / (rss1 / dof));
  r.dof = q;
  r.p_value = boost::math::cdf(boost::math::complement(boost::math::fisher_f(q, dof), r.statistic));
  return r;
}

double bic(double rss, int p, int n) {
  return n * std::log(std::max(rss, 1e-300) / n) + p * std::log(static_cast<double>(n));
}

}  // namespace lever::residual_tests
