#pragma once
// Statistical tests on fit residuals, for the discrepancy workflow (docs/diagnose.md §S):
// whiteness (Ljung-Box, Wald-Wolfowitz runs), periodogram of unevenly sampled data
// (Lomb-Scargle), trend, and the nested-model F-test.

#include <span>
#include <vector>

namespace lever::residual_tests {

struct TestResult {
  double statistic = 0.0;
  double dof = 0.0;
  double p_value = 1.0;
};

/// Ljung-Box portmanteau test on a sequence (taken in time order) with h lags:
/// Q = n (n + 2) sum_k rho_k^2 / (n - k), chi-square with h dof under whiteness; rho about
/// zero, not the mean (stats::ljung_box, the fit's definition).
TestResult ljung_box(std::span<const double> x, int lags);

/// Default number of lags for n samples: the fit's n / 4 (0 below 8 samples; stats.hpp).
int default_lags(std::size_t n);

/// Two-sided runs test about zero (signs of the residuals), normal approximation.
TestResult runs_test(std::span<const double> x);

/// Least-squares slope of x against t and its two-sided p-value (t-test on the slope).
TestResult trend_test(std::span<const double> t, std::span<const double> x);

/// Normalized Lomb-Scargle periodogram (Press & Rybicki form) at the given frequencies (Hz).
std::vector<double> lomb_scargle(std::span<const double> t_s, std::span<const double> x,
                                 std::span<const double> freq_hz);

struct Peak {
  double frequency_hz = 0.0;
  double power = 0.0;             ///< normalized power (variance units)
  double false_alarm = 1.0;       ///< probability of a peak this high in white noise
};

/// The highest peaks (local maxima, at least `min_separation_hz` apart), best first, on a grid
/// from f_min to f_max with oversampling 5 relative to 1/T.
std::vector<Peak> periodogram_peaks(std::span<const double> t_s, std::span<const double> x, double f_min_hz,
                                    double f_max_hz, int max_peaks, double min_separation_hz);

/// Nested-model F-test: model 1 (p1 parameters) adds q = p1 - p0 parameters to model 0.
TestResult f_test(double rss0, double rss1, int p0, int p1, int n);

/// Bayesian information criterion for Gaussian residuals: n ln(rss / n) + p ln(n).
double bic(double rss, int p, int n);

}  // namespace lever::residual_tests
