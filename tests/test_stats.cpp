// Tests of the one statistics module (module stats): each function against an independent
// source: tabulated quantiles, a direct O(n^2) evaluation of the same sums, and the definition.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Dense>

#include "lever/estimation/discrepancy.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/estimation/residual_tests.hpp"
#include "lever/estimation/stats.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"

using namespace lever;

namespace {
std::vector<double> gaussian(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> v(n);
  double drift = 0.0;
  for (double& x : v) {
    drift = 0.7 * drift + g(rng);  // AR(1): the lags carry something to compare
    x = drift;
  }
  return v;
}
}  // namespace

TEST_CASE("chi-square tail and Student t quantile match tables", "[stats]") {
  // 95% points of chi-square (1 and 10 dof) and Student t (41 dof): standard tables.
  CHECK(stats::chi2_sf(3.841458820694124, 1) == Approx(0.05).epsilon(1e-9));
  CHECK(stats::chi2_sf(18.307038053275146, 10) == Approx(0.05).epsilon(1e-9));
  CHECK(stats::chi2_sf(0.0, 3) == 1.0);
  CHECK(stats::t95(41) == Approx(2.0195409704).epsilon(1e-8));
  CHECK(stats::t95(0) == Approx(1.959963985).epsilon(1e-8));
}

TEST_CASE("the autocorrelation by FFT equals the direct lag sums on a long record", "[stats]") {
  // 40,000 samples with 10,000 lags take the FFT path; the direct sums here are the definition.
  const std::vector<double> u = gaussian(40000, 1);
  const int kmax = 10000;
  double r0 = 0.0;
  const std::vector<double> rho = stats::autocorrelation(u, kmax, &r0);
  double s0 = 0.0;
  for (double x : u) s0 += x * x;
  CHECK(r0 == Approx(s0 / 40000.0).epsilon(1e-12));
  for (int k : {1, 2, 7, 100, 5000, 10000}) {
    double s = 0.0;
    for (std::size_t i = 0; i + static_cast<std::size_t>(k) < u.size(); ++i) s += u[i] * u[i + static_cast<std::size_t>(k)];
    INFO("lag " << k);
    CHECK(rho[static_cast<std::size_t>(k)] == Approx(s / s0).margin(1e-12));
  }
  CHECK(rho[1] == Approx(0.7).margin(0.02));  // the AR(1) coefficient
}

TEST_CASE("the banded Toeplitz product equals the dense matrix product", "[stats]") {
  for (std::size_t n : {std::size_t{50}, std::size_t{6000}}) {  // direct and FFT paths
    const std::vector<double> xs = gaussian(n, 2);
    const Eigen::Map<const Eigen::VectorXd> x(xs.data(), static_cast<Eigen::Index>(n));
    std::vector<double> r = {2.0, -0.5, 0.25, 0.125};
    if (n > 100) r.resize(1500, 0.001);
    const Eigen::VectorXd y = stats::toeplitz_times(r, x);
    for (std::size_t i : {std::size_t{0}, std::size_t{1}, n / 2, n - 1}) {
      double s = 0.0;
      for (std::size_t j = 0; j < n; ++j) {
        const std::size_t lag = i > j ? i - j : j - i;
        if (lag < r.size()) s += r[lag] * x(static_cast<Eigen::Index>(j));
      }
      INFO("n " << n << " row " << i);
      CHECK(y(static_cast<Eigen::Index>(i)) == Approx(s).margin(1e-10));
    }
  }
}

TEST_CASE("Ljung-Box follows its definition and is near its nominal size", "[stats]") {
  const std::vector<double> u = gaussian(200, 3);
  const stats::LjungBox lb = stats::ljung_box(u);
  CHECK(lb.lags == 50);
  double s0 = 0.0, q = 0.0;
  for (double x : u) s0 += x * x;
  for (int k = 1; k <= 50; ++k) {
    double s = 0.0;
    for (std::size_t i = 0; i + static_cast<std::size_t>(k) < u.size(); ++i) s += u[i] * u[i + static_cast<std::size_t>(k)];
    q += (s / s0) * (s / s0) / (200.0 - k);
  }
  CHECK(lb.q == Approx(200.0 * 202.0 * q).epsilon(1e-12));
  CHECK(lb.p < 1e-6);  // AR(1) with 0.7 is far from white
  CHECK(stats::ljung_box(std::vector<double>(7, 1.0)).lags == 0);  // fewer than 8 samples: no test
}

TEST_CASE("correlation from a covariance", "[stats]") {
  Eigen::MatrixXd c(3, 3);
  c << 4.0, 1.0, 0.0, 1.0, 9.0, 0.0, 0.0, 0.0, 0.0;  // third parameter fixed
  const Eigen::MatrixXd r = stats::correlation(c);
  CHECK(r(0, 1) == Approx(1.0 / 6.0));
  CHECK(r(1, 0) == Approx(1.0 / 6.0));
  CHECK(r(2, 2) == 1.0);
  CHECK(r(0, 2) == 0.0);
}

TEST_CASE("lever-fit and diagnose report the same whiteness statistic for the same residuals", "[stats][gem8]") {
  const TwoBodyModel model(rocket_preset("gem8"));
  const FitResult f =
      fit(model, select_samples(read_lever_csv(std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv")));
  // The residual test of the diagnose workflow on the fit's residuals (mrad; the whitening is
  // one factor per channel, which the autocorrelation does not see).
  const residual_tests::TestResult p =
      residual_tests::ljung_box(f.pitch.residual_mrad, residual_tests::default_lags(f.pitch.residual_mrad.size()));
  const residual_tests::TestResult y =
      residual_tests::ljung_box(f.yaw.residual_mrad, residual_tests::default_lags(f.yaw.residual_mrad.size()));
  CHECK(p.dof == f.pitch.ljung_box_lags);
  CHECK(y.dof == f.yaw.ljung_box_lags);
  CHECK(p.statistic == Approx(f.pitch.ljung_box_q).epsilon(1e-12));
  CHECK(y.statistic == Approx(f.yaw.ljung_box_q).epsilon(1e-12));
  CHECK(stats::chi2_sf(p.statistic + y.statistic, p.dof + y.dof) == Approx(f.ljung_box_p).epsilon(1e-12));
}

TEST_CASE("the robust noise scale is 1.4826 median |x|, and is sigma for Gaussian noise", "[stats]") {
  // Odd count: the middle value; even count: the mean of the two middle values.
  const std::vector<double> odd = {3.0, -1.0, 2.0, -5.0, 0.5};
  CHECK(stats::median_abs(odd) == 2.0);
  const std::vector<double> even = {-4.0, 1.0, 3.0, -2.0};
  CHECK(stats::median_abs(even) == 2.5);
  CHECK(stats::median_abs(std::vector<double>{}) == 0.0);
  // 1 / Phi^-1(3/4), the constant that makes the scale consistent for a Gaussian.
  CHECK(stats::kMadToSigma == Approx(1.0 / 0.6744897501960817).epsilon(1e-15));
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.0, 0.3);
  std::vector<double> v(20000);
  for (double& x : v) x = g(rng);
  CHECK(stats::mad_sigma(v) == Approx(0.3).epsilon(0.02));
  // A few gross samples leave it where it was; the RMS is pulled far off.
  std::vector<double> spoiled = v;
  for (std::size_t i = 0; i < 100; ++i) spoiled[i * 200] = 1e3;
  CHECK(stats::mad_sigma(spoiled) == Approx(0.3).epsilon(0.03));
  CHECK(stats::rms(spoiled) > 10.0);
}

TEST_CASE("RMS and the least-squares slope against their definitions", "[stats]") {
  CHECK(stats::rms(std::vector<double>{3.0, -4.0}) == Approx(std::sqrt(12.5)));
  CHECK(stats::rms(std::vector<double>{}) == 0.0);
  // A line is recovered exactly; a symmetric bump about the middle has no slope.
  const std::vector<double> t = {0.0, 0.1, 0.2, 0.3, 0.4};
  std::vector<double> line(t.size()), bump(t.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    line[i] = 2.0 - 7.5 * t[i];
    bump[i] = (t[i] - 0.2) * (t[i] - 0.2);
  }
  CHECK(stats::least_squares_slope(t, line) == Approx(-7.5).epsilon(1e-12));
  CHECK(stats::least_squares_slope(t, bump) == Approx(0.0).margin(1e-14));
  CHECK(stats::least_squares_slope(std::vector<double>{1.0}, std::vector<double>{2.0}) == 0.0);
}

TEST_CASE("the chi-square upper quantile inverts the tail", "[stats]") {
  CHECK(stats::chi2_upper_quantile(0.05, 1) == Approx(3.841458820694124).epsilon(1e-12));
  CHECK(stats::chi2_upper_quantile(0.05, 10) == Approx(18.307038053275146).epsilon(1e-12));
  for (const double dof : {1.0, 3.0, 40.0})
    for (const double tail : {0.3, 1e-3, 1e-9}) CHECK(stats::chi2_sf(stats::chi2_upper_quantile(tail, dof), dof) == Approx(tail).epsilon(1e-9));
}

TEST_CASE("the coloured covariance keeps the lags a white sequence would not show", "[stats]") {
  // White noise: the kept lags are few (each lag leaves the 95% band with probability 0.05),
  // and with none kept the covariance is the white one, r0 n / dof.
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> white(4000);
  for (double& x : white) x = g(rng);
  const stats::ColouredLags w = stats::coloured_lags(white);
  CHECK(w.acf.size() == 1001);
  CHECK(w.r0 == Approx(1.0).epsilon(0.05));
  stats::ColouredLags none = w;
  none.lags = 0;
  const std::vector<double> R0 = stats::lag_covariances(none, 1.25, true);
  REQUIRE(R0.size() == 1);
  CHECK(R0[0] == Approx(1.25 * w.r0).epsilon(1e-15));
  // AR(1) with phi = 0.7: lag 1 is kept, near 0.7, and the Bartlett inflation of a mean is
  // below the true (1 + phi) / (1 - phi) = 5.67 but well above 1.
  const std::vector<double> ar = gaussian(4000, 5);
  const stats::ColouredLags c = stats::coloured_lags(ar);
  CHECK(c.lags >= 5);
  CHECK(c.acf[1] == Approx(0.7).margin(0.04));
  const double kappa = stats::bartlett_inflation(c);
  CHECK(kappa > 2.5);
  CHECK(kappa < 5.67 * 1.1);
  const std::vector<double> Rw = stats::lag_covariances(c, 1.0, true);
  const std::vector<double> Rp = stats::lag_covariances(c, 1.0, false);
  CHECK(Rw[1] == Approx(Rp[1] * (1.0 - 1.0 / (c.lags + 1.0))).epsilon(1e-14));
  // Fewer than 8 samples: no lag is kept, whatever the sequence.
  CHECK(stats::coloured_lags(std::vector<double>{1, 1, 1, 1, 1, 1, 1}).lags == 0);
}

TEST_CASE("the white band holds about 95% of a white sequence's lags and lag 1 of an AR(1) is phi", "[stats][acf]") {
  // Bartlett: rho_k of n white samples is about N(0, 1/n) for k >= 1, so the band
  // 1.96 / sqrt(n) holds each lag with probability 0.95 (the normal quantile from a table).
  const std::size_t n = 2000;
  const int lags = 50;
  int inside = 0, total = 0;
  for (unsigned seed = 1; seed <= 20; ++seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> g(0.0, 1.0);
    std::vector<double> u(n);
    for (double& x : u) x = g(rng);
    const stats::AutocorrelationBand a = stats::autocorrelation_band(u, lags);
    REQUIRE(a.rho.size() == static_cast<std::size_t>(lags + 1));
    CHECK(a.band == Approx(1.959963984540054 / std::sqrt(2000.0)).epsilon(1e-15));
    inside += lags - a.lags_outside();
    total += lags;
  }
  // 1000 lags: 0.95 +- 0.007 (binomial); 3.5 sigma either way.
  const double fraction = static_cast<double>(inside) / total;
  CHECK(fraction > 0.925);
  CHECK(fraction < 0.975);

  // AR(1) x_t = phi x_{t-1} + e_t: rho_k = phi^k; the estimate's sigma is ~sqrt((1 - phi^2) / n).
  const double phi = 0.6;
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> x(20000);
  double prev = 0.0;
  for (double& v : x) v = prev = phi * prev + g(rng);
  const stats::AutocorrelationBand a = stats::autocorrelation_band(x, 5);
  CHECK(a.rho[0] == 1.0);
  CHECK(std::abs(a.rho[1] - phi) < 0.03);
  CHECK(std::abs(a.rho[2] - phi * phi) < 0.03);
  CHECK(a.lags_outside() == 5);
  // Other levels: the 99% quantile 2.5758 (table).
  CHECK(stats::white_band(10000, 0.99) == Approx(2.5758293035489 / 100.0).epsilon(1e-12));
  CHECK(stats::white_band(0) == 0.0);
  CHECK(stats::autocorrelation_band(std::vector<double>{}, 5).rho.empty());
}

TEST_CASE("the fit's and diagnose's residual autocorrelation are the residual's lag sums, with the white band",
          "[stats][acf][gem8]") {
  const Rocket rocket = rocket_preset("gem8");
  const TwoBodyModel model(rocket);
  const FitSamples s = select_samples(read_lever_csv(std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv"));
  // sum_i r_i r_{i+k} / sum_i r_i^2, written out here.
  auto direct = [](const std::vector<double>& r, std::size_t k) {
    double num = 0.0, den = 0.0;
    for (std::size_t i = 0; i < r.size(); ++i) {
      den += r[i] * r[i];
      if (i + k < r.size()) num += r[i] * r[i + k];
    }
    return num / den;
  };
  const FitResult f = fit(model, s);
  for (const ChannelFit* ch : {&f.pitch, &f.yaw}) {
    REQUIRE(ch->acf.size() > 2);
    CHECK(ch->acf_band == Approx(1.959963984540054 / std::sqrt(static_cast<double>(ch->n))).epsilon(1e-15));
    for (std::size_t k = 0; k < ch->acf.size(); ++k) CHECK(ch->acf[k] == Approx(direct(ch->residual_mrad, k)).margin(1e-12));
  }
  const DiagnoseResult d = diagnose(rocket, s);
  const ExtendedFit& base = d.steps.front().fit;
  for (const auto& [a, r] : {std::pair{&d.base_diagnostics.acf_pitch, &base.pitch_residual_mrad},
                             std::pair{&d.base_diagnostics.acf_yaw, &base.yaw_residual_mrad}}) {
    REQUIRE(a->rho.size() ==
            static_cast<std::size_t>(std::min(stats::ljung_box_lags(r->size()), 50)) + 1);
    CHECK(a->n == r->size());
    CHECK(a->band == Approx(1.959963984540054 / std::sqrt(static_cast<double>(r->size()))).epsilon(1e-15));
    for (std::size_t k = 0; k < a->rho.size(); ++k) CHECK(a->rho[k] == Approx(direct(*r, k)).margin(1e-12));
  }
}
