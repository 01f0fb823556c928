#pragma once
// The one statistics module (docs/fitting.md §2): chi-square tail, Student's t quantile, the
// autocorrelation of a residual sequence, the Ljung-Box whiteness statistic and correlations
// from a covariance. The fit (estimation/fit.cpp) and the diagnose residual tests
// (estimation/residual_tests.cpp) both use these, so that both report the same whiteness
// statistic for the same residuals.

#include <cstddef>
#include <span>
#include <vector>

#include <Eigen/Core>

namespace lever::stats {

/// The two-sided 95% quantile of the standard normal, Phi^-1(0.975). Named once here because
/// several places must agree to the last bit: t95 for known noise (dof <= 0), the graphical
/// method's intervals and "interval_factor" in the report, and the 95% band of a white
/// sequence's autocorrelation in the fit's choice of coloured lags.
inline constexpr double kNormal95 = 1.959963984540054;

/// Upper tail probability of a chi-square with `dof` degrees of freedom (1 for dof <= 0 or
/// q <= 0): the regularised upper incomplete gamma function Q(dof/2, q/2).
double chi2_sf(double q, double dof);

/// The chi-square (`dof`) value whose upper tail equals that of q / dof under Fisher's F(dof,
/// denominator_dof): a quadratic form q = d' S d whose S comes from a variance estimated with
/// denominator_dof degrees of freedom is F-distributed, not chi-square (heavier tails); this
/// puts such terms on the chi-square scale so that they can be summed and tested as one. q
/// itself for denominator_dof infinite (a known variance) or q <= 0.
double chi2_equivalent_of_f(double q, double dof, double denominator_dof);

/// Two-sided 95% quantile of Student's t (kNormal95 for dof <= 0, "known noise").
double t95(int dof);

/// Autocorrelation R(k)/R(0), k = 0..kmax, of a sequence in time order, with the biased
/// 1/n normalisation and no mean removed (residuals of a fit are judged about zero, not about
/// their own mean). R(0) = sum u^2 / n goes to *r0 when given. Cost O(n kmax) for short
/// records, O(n log n) by FFT for long ones (the same numbers to rounding).
std::vector<double> autocorrelation(std::span<const double> u, int kmax, double* r0 = nullptr);

/// The lags of a residual's autocorrelation that the coloured covariance keeps (docs/fitting.md
/// §2): the autocorrelation up to kmax = n / 4 (at least 1, at most n - 1), and K, the last lag
/// outside the 95% band kNormal95 / sqrt(n) of a white sequence; none (K = 0) below 8 samples.
struct ColouredLags {
  std::vector<double> acf;  ///< R(k) / R(0), k = 0..kmax
  double r0 = 0.0;          ///< R(0) = sum u^2 / n
  int lags = 0;             ///< K
};
ColouredLags coloured_lags(std::span<const double> residual);

/// The kept lags' covariances R(k) = w_k r0 dof_factor acf(k), k = 0..K, for the sandwich's
/// middle term (toeplitz_quadratic_forms). With `bartlett` w_k = 1 - k / (K + 1) (Newey-West: the
/// middle term is then positive semi-definite whatever the sample autocorrelation), else 1.
/// dof_factor = n / dof puts the residual's variance on the noise's scale, so that with K = 0 the
/// correction is the white covariance.
std::vector<double> lag_covariances(const ColouredLags& lags, double dof_factor, bool bartlett);

/// The variance inflation 1 + 2 sum_k w_k acf(k) of a mean over the kept lags (Bartlett w_k):
/// how much more a coloured residual of this shape varies than a white one.
double bartlett_inflation(const ColouredLags& lags);

/// Phi^-1's factor for a Gaussian's sigma from its median absolute value: 1 / Phi^-1(3/4).
inline constexpr double kMadToSigma = 1.482602218505602;

/// Median of |x| (the mean of the two middle values for an even count), 0 for none.
double median_abs(std::span<const double> x);

/// kMadToSigma median |x|: the noise sigma of a zero-mean sequence that a few gross samples
/// cannot inflate.
double mad_sigma(std::span<const double> x);

/// Root mean square, 0 for no values.
double rms(std::span<const double> x);

/// Slope of the least-squares line through (t, x), 0 for fewer than two points or one time.
double least_squares_slope(std::span<const double> t, std::span<const double> x);

/// The chi-square (`dof`) value exceeded with probability `tail` (0 < tail < 1).
double chi2_upper_quantile(double tail, double dof);

/// The half-width z / sqrt(n) of the band inside which the autocorrelation of n samples of a
/// white sequence stays at each lag with probability `confidence` (z the two-sided normal
/// quantile; Bartlett's large-n variance 1/n of rho_k, k >= 1). kNormal95 / sqrt(n) exactly at
/// 0.95; 0 for n = 0.
double white_band(std::size_t n, double confidence = 0.95);

/// A residual's autocorrelation with the band of a white sequence (MATLAB's `resid`): what the
/// fit and diagnose figures draw and their JSON carries.
struct AutocorrelationBand {
  std::vector<double> rho;  ///< rho_k = R(k) / R(0), k = 0..lags (autocorrelation above)
  double band = 0.0;        ///< white_band(n, confidence)
  double confidence = 0.95;
  std::size_t n = 0;        ///< samples
  /// How many lags k >= 1 lie outside +-band.
  int lags_outside() const;
};

/// The autocorrelation of `u` (time order, about zero) at lags 0..lags with its white band.
AutocorrelationBand autocorrelation_band(std::span<const double> u, int lags, double confidence = 0.95);

/// Lags h of the Ljung-Box statistic for n samples: n / 4 (at least 1, at most n - 1), and 0
/// (no test) for fewer than 8 samples.
int ljung_box_lags(std::size_t n);

struct LjungBox {
  double q = 0.0;  ///< Q = n (n + 2) sum_{k=1..h} rho_k^2 / (n - k)
  int lags = 0;    ///< h (0: too few samples, no test)
  double p = 1.0;  ///< chi-square tail of Q with h degrees of freedom
};

/// Ljung-Box statistic from an autocorrelation (rho_0 = 1 first) of n samples, h lags.
LjungBox ljung_box(std::span<const double> rho, std::size_t n, int lags);

/// Ljung-Box statistic of a sequence with ljung_box_lags(n) lags.
LjungBox ljung_box(std::span<const double> u);

/// How a correlation is rounded. The views that print correlations were written with three
/// roundings of the same quotient, which differ in the last bit, and their bytes are kept.
enum class CorrelationRounding {
  kSigmaProduct,  ///< C_ab / (s_a s_b), exactly 1 on the diagonal (the fit's estimates)
  kJointRoot,     ///< C_ab / sqrt(C_aa C_bb), exactly 1 on the diagonal (the graphical estimate)
  kPlan,          ///< C_ab / (s_a s_b) on the diagonal too (the plan's table and JSON)
};

/// Correlation matrix of a covariance: C_ab / (s_a s_b), 0 where a sigma is zero (a fixed
/// parameter); `rounding` says how the quotient is formed.
Eigen::MatrixXd correlation(const Eigen::MatrixXd& covariance,
                            CorrelationRounding rounding = CorrelationRounding::kSigmaProduct);

/// y = T x with T the symmetric Toeplitz matrix T_ij = r(|i - j|) for |i - j| < r.size() and 0
/// beyond: the banded sums sum_j r(|i-j|) x_j of the coloured-residual covariance, O(n L)
/// directly or O(n log n) by FFT.
Eigen::VectorXd toeplitz_times(std::span<const double> r, const Eigen::Ref<const Eigen::VectorXd>& x);

/// X' T X for an n x p matrix X and T as in toeplitz_times: the middle term
/// sum_i sum_j X_i' r(|i-j|) X_j of the coloured-residual sandwich (docs/fitting.md §2).
/// Short records: T X column by column (toeplitz_times) and the product, as before. Long ones
/// (n (2L - 1) above 2^20 multiply-adds): by Parseval on zero-padded real FFTs,
/// (X' T X)_ab = (1/m) sum_f conj(X_a(f)) K(f) X_b(f), K the (real) transform of the symmetric
/// kernel: p + 1 transforms and no inverse ones, the same numbers to rounding.
Eigen::MatrixXd toeplitz_quadratic_forms(std::span<const double> r, const Eigen::Ref<const Eigen::MatrixXd>& X);

/// P(|x| <= radius) for a Gaussian x ~ N(mean, covariance) in the plane: a one-dimensional
/// Gauss-Legendre integral along the covariance's narrower principal axis of the normal
/// probability of the chord across the other (docs/goal.md). 0 for radius <= 0.
double disk_probability(const Eigen::Vector2d& mean, const Eigen::Matrix2d& covariance, double radius);

/// The distribution of the magnitude t = |w_hat| of a planar Gaussian estimate w_hat ~ N(w, C)
/// whose true vector has |w| = rho: P(|w_hat| <= t) at the least (`low`) and the most (`high`)
/// favourable direction of w (one value for an isotropic C: the noncentral chi with two
/// degrees of freedom, Rice). Both fall with rho (Anderson's theorem) and rise with t.
struct MagnitudeCdf {
  double low = 0.0;
  double high = 0.0;
};
MagnitudeCdf magnitude_cdf(double t, double rho, const Eigen::Matrix2d& covariance);

/// One planar estimate of a rate vector with its covariance and its weight in a mixture (1 for
/// a single fit; the BIC weights of the credible models under diagnose).
struct PlanarEstimate {
  Eigen::Vector2d value = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
  double weight = 1.0;
};

/// The probability that the true magnitude exceeds `goal` (docs/goal.md): the confidence
/// distribution of |w| from the sampling distribution of |w_hat|, p = P(|w_hat'| <= |w_hat|)
/// when |w| = goal, taken at the least favourable direction of w on the side of 1/2 it lies
/// on (low when low > 1/2, high when high < 1/2, else 1/2), weight-averaged over a mixture.
/// With this p, `p > c` happens with probability at most 1 - c when |w| <= goal and `p < 1 - c`
/// with probability at most 1 - c when |w| >= goal, for any covariance and direction.
double exceedance_probability(std::span<const PlanarEstimate> estimates, double goal);

/// A confidence interval for a magnitude |w| >= 0 at `level` (docs/goal.md): the Neyman
/// inversion of the same sampling distribution with the lower tail beta(rho) =
/// (1 - level) / 2 * (1 - exp(-rho^2 / (2 s^2))), s^2 = tr C / 2, and the upper tail the rest, so that
/// it covers at `level` at every |w| including 0 and is never empty or below zero.
struct MagnitudeInterval {
  double low = 0.0;
  double high = 0.0;
};
MagnitudeInterval magnitude_interval(std::span<const PlanarEstimate> estimates, double level);

}  // namespace lever::stats
