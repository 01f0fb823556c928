// Tests of the least-squares fit (module fit). Each case checks an outcome that a wrong model,
// a wrong Jacobian, a wrong weighting or a wrong covariance would change: the GEM 8 records
// against their generating values, the reported sigmas against Monte Carlo spreads, robust
// losses against injected outliers, and identifiability against what the data can determine.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>
#include <random>
#include <string>

#include <Eigen/Dense>

#include "lever/errors.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"
#include "support/paper_values.hpp"

using namespace lever;

namespace {

// Generating values of the two GEM 8 files (datasets/gem8/README.md).
Params truth_lsq() { return test::paper_gem8_lsq_display(); }
Params truth_graphical() { return test::paper_gem8_graphical_display(); }
// 1-sigma for this sampling and sigma = 0.10 mrad: datasets/gem8/README.md, "What a correct fit
// should give" (the Cramer-Rao bound of the 6-parameter fit).
Params readme_sigma() {
  Params s;
  s << 0.0425, 0.0459, 10.4, 10.1, 0.598, 0.616;
  return s;
}

const TwoBodyModel& gem8() {
  static const TwoBodyModel model(rocket_preset("gem8"));
  return model;
}

std::string dataset(const char* name) { return std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/" + name; }

FitSamples gem8_samples(const char* name) { return select_samples(read_lever_csv(dataset(name))); }

/// Synthetic record at the GEM 8 instants of lever.csv: closed form + Gaussian noise.
struct Synth {
  std::vector<double> tp, ty;  // ms
  Synth() {
    const LeverRecord r = read_lever_csv(dataset("lever.csv"));
    tp = r.pitch.time_ms;
    ty = r.yaw.time_ms;
  }
  FitSamples make(const Params& truth, std::mt19937& rng, double sigma) const {
    std::normal_distribution<double> noise(0.0, sigma);
    std::vector<double> vp, vy;
    for (double t : tp) vp.push_back(gem8().nose_angles(to_si(truth), t / 1000.0).pitch_rad * 1000.0 + noise(rng));
    for (double t : ty) vy.push_back(gem8().nose_angles(to_si(truth), t / 1000.0).yaw_rad * 1000.0 + noise(rng));
    return make_samples(tp, vp, ty, vy);
  }
};

double combined_rms(const FitResult& f) {
  double s = 0.0;
  for (double r : f.pitch.residual_mrad) s += r * r;
  for (double r : f.yaw.residual_mrad) s += r * r;
  return std::sqrt(s / f.n_samples);
}

void check_regression(const char* file, const Params& truth) {
  INFO("file " << file);
  const FitResult f = fit(gem8(), gem8_samples(file));
  REQUIRE(f.n_samples == 47);
  REQUIRE(f.n_free == 6);
  for (int j = 0; j < kNumParams; ++j) {
    INFO(param_names()[static_cast<std::size_t>(j)] << ": " << f.value(j) << " +- " << f.sigma(j) << " truth "
                                                     << truth(j) << " README sigma " << readme_sigma()(j));
    CHECK(std::abs(f.value(j) - truth(j)) < 3.0 * f.sigma(j));
    CHECK(f.sigma(j) == Approx(readme_sigma()(j)).epsilon(0.25));
  }
  // README: residual RMS close to 0.10 sqrt(41/47) = 0.093 mrad; the RMS of 47 residuals
  // scatters by about 11% (1/sqrt(2 * 41)).
  CHECK(combined_rms(f) == Approx(0.093).margin(0.012));
  // Mallaunch: |omega'| = C |(dTheta_n0, dPsi_n0)| against C times the true rates.
  const double C = gem8().precession_share();
  const double mag = C * std::hypot(f.value(kThetaRateN0), f.value(kPsiRateN0));
  const double true_mag = C * std::hypot(truth(kThetaRateN0), truth(kPsiRateN0));
  const Eigen::Vector2d r(f.value(kThetaRateN0), f.value(kPsiRateN0));
  const Eigen::Vector2d g = C * r / r.norm();
  const double mag_sigma = std::sqrt(g.dot(f.covariance.block<2, 2>(kThetaRateN0, kThetaRateN0) * g));
  INFO("mallaunch " << mag << " +- " << mag_sigma << " true " << true_mag);
  CHECK(std::abs(mag - true_mag) < 3.0 * mag_sigma);
  CHECK_FALSE(f.coloured_headline);  // the shipped residuals are white noise
  CHECK(f.warnings.empty());
}

}  // namespace

TEST_CASE("GEM 8 lever.csv: least squares recovers the paper's estimates", "[fit][gem8]") {
  check_regression("lever.csv", truth_lsq());
}

TEST_CASE("GEM 8 lever-graphical.csv: least squares recovers the generating values", "[fit][gem8]") {
  check_regression("lever-graphical.csv", truth_graphical());
}

TEST_CASE("known noise 0.1 mrad gives the README's 1-sigma (Cramer-Rao bound)", "[fit][gem8]") {
  FitOptions o;
  o.pitch_noise_mrad = 0.1;
  o.yaw_noise_mrad = 0.1;
  const FitResult f = fit(gem8(), gem8_samples("lever.csv"), o);
  for (int j = 0; j < kNumParams; ++j) {
    INFO(param_names()[static_cast<std::size_t>(j)]);
    // The README gives 3 significant digits; given noise means no rescaling.
    CHECK(f.sigma(j) == Approx(readme_sigma()(j)).epsilon(0.006));
  }
  CHECK(f.variance_factor == 1.0);
  CHECK(f.pitch.noise_source == NoiseSource::kGiven);
  CHECK(f.interval_factor == Approx(1.959964).epsilon(1e-6));
}

TEST_CASE("the white covariance from the pass's QR equals an independent (J'WJ)^-1", "[fit][gem8]") {
  // The fit reads (J'WJ)^-1 off the QR it solved with (it used to call ceres::Covariance
  // DENSE_SVD, which the baseline comparison tools/compare-json.py matched to 1e-11); here it
  // is checked against the normal equations built from the public influence matrix.
  FitOptions o;
  o.pitch_noise_mrad = 0.1;
  o.yaw_noise_mrad = 0.12;
  o.fixed[kAlphaZ] = 3.214;
  const FitSamples s = gem8_samples("lever.csv");
  const FitResult f = fit(gem8(), s, o);
  const Eigen::MatrixXd H = stacked_influence(gem8(), s);
  Eigen::MatrixXd J(H.rows(), 5);
  for (Eigen::Index i = 0; i < H.rows(); ++i) {
    const double w = i < static_cast<Eigen::Index>(s.pitch.size()) ? 1.0 / 0.1 : 1.0 / 0.12;
    J.row(i) = H.row(i).head(5) * w;
  }
  const Eigen::MatrixXd c = (J.transpose() * J).inverse();
  for (int a = 0; a < kNumParams; ++a) {
    for (int b = 0; b < kNumParams; ++b) {
      const double expected = a < 5 && b < 5 ? c(a, b) : 0.0;
      INFO(a << "," << b);
      CHECK(f.cov_white(a, b) == Approx(expected).epsilon(1e-9).margin(1e-12 * std::sqrt(c(0, 0) * c(3, 3))));
    }
  }
}

TEST_CASE("estimates and sigmas are honest over 200 noise realizations", "[fit][montecarlo]") {
  const Synth synth;
  const Params truth = truth_lsq();
  std::mt19937 rng(20240613);
  const int runs = 200;
  Params sum = Params::Zero(), sum2 = Params::Zero(), sigma_sum = Params::Zero();
  for (int r = 0; r < runs; ++r) {
    const FitResult f = fit(gem8(), synth.make(truth, rng, 0.1));
    const Params e = f.value - truth;
    sum += e;
    sum2 += e.cwiseProduct(e);
    sigma_sum += f.sigma;
  }
  for (int j = 0; j < kNumParams; ++j) {
    const double mean = sum(j) / runs;
    const double sd = std::sqrt((sum2(j) - runs * mean * mean) / (runs - 1));
    const double reported = sigma_sum(j) / runs;
    INFO(param_names()[static_cast<std::size_t>(j)] << ": spread " << sd << ", mean reported sigma " << reported
                                                     << ", bias " << mean);
    CHECK(sd == Approx(reported).epsilon(0.15));
    CHECK(std::abs(mean) < 0.2 * reported);
  }
}

TEST_CASE("a Huber loss resists outliers that pull plain least squares off", "[fit][robust]") {
  const Synth synth;
  const Params truth = truth_lsq();
  std::mt19937 rng(99);
  FitSamples s = synth.make(truth, rng, 0.1);
  s.pitch.value_mrad[5] += 10.0;  // three 10 mrad outliers (e.g. misread film frames)
  s.pitch.value_mrad[12] += 10.0;
  s.yaw.value_mrad[9] += 10.0;
  const Params clean = readme_sigma();

  const FitResult plain = fit(gem8(), s);
  double worst_plain = 0.0;
  for (int j = 0; j < kNumParams; ++j) worst_plain = std::max(worst_plain, std::abs(plain.value(j) - truth(j)) / clean(j));
  INFO("plain least squares: worst error " << worst_plain << " clean sigmas");
  CHECK(worst_plain > 10.0);  // visibly pulled off

  FitOptions o;
  o.loss = parse_loss("huber:0.3");
  const FitResult huber = fit(gem8(), s, o);
  for (int j = 0; j < kNumParams; ++j) {
    INFO(param_names()[static_cast<std::size_t>(j)] << ": huber " << huber.value(j) << " +- " << huber.sigma(j));
    CHECK(std::abs(huber.value(j) - truth(j)) < 3.0 * huber.sigma(j));
    CHECK(std::abs(huber.value(j) - truth(j)) < 3.0 * clean(j));
  }
  // The robust noise estimate is not blown up by the outliers the way the RMS is.
  CHECK(huber.pitch.noise_mrad < 0.3);
  CHECK(plain.pitch.noise_mrad > 1.0);

  o.loss = parse_loss("cauchy:0.3");
  const FitResult cauchy = fit(gem8(), s, o);
  for (int j = 0; j < kNumParams; ++j) CHECK(std::abs(cauchy.value(j) - truth(j)) < 3.0 * clean(j));

  // A solve that stops before converging is a FitError, not a silently wrong estimate.
  o.max_iterations = 1;
  try {
    (void)fit(gem8(), s, o);
    FAIL("no FitError");
  } catch (const FitError& e) {
    CHECK(std::string(e.what()).find("did not converge") != std::string::npos);
  }
}

TEST_CASE("fixing a parameter (--fix) holds it exactly and never widens the others", "[fit][fix]") {
  const FitSamples s = gem8_samples("lever.csv");
  FitOptions o;
  o.pitch_noise_mrad = 0.1;  // same weights in both fits, so that sigmas compare exactly
  o.yaw_noise_mrad = 0.1;
  const FitResult free_fit = fit(gem8(), s, o);
  for (int fixed : {static_cast<int>(kThetaN0), static_cast<int>(kAlphaZ)}) {
    FitOptions of = o;
    const double value = fixed == kAlphaZ ? 3.214 : 0.8722;
    of.fixed[static_cast<std::size_t>(fixed)] = value;
    const FitResult f = fit(gem8(), s, of);
    INFO("fixed " << param_names()[static_cast<std::size_t>(fixed)]);
    CHECK(f.value(fixed) == value);  // exactly
    CHECK(f.sigma(fixed) == 0.0);
    CHECK(f.n_free == 5);
    CHECK(f.dof == 42);
    for (int j = 0; j < kNumParams; ++j) {
      if (j == fixed) continue;
      CHECK(f.sigma(j) <= free_fit.sigma(j) * (1.0 + 1e-9));
    }
  }
  // Fixing alpha_z, strongly correlated with dTheta_n0 (-0.996), shrinks that sigma a lot.
  FitOptions of = o;
  of.fixed[kAlphaZ] = 3.214;
  const FitResult f = fit(gem8(), s, of);
  CHECK(f.sigma(kThetaRateN0) < 0.2 * free_fit.sigma(kThetaRateN0));
}

TEST_CASE("fewer samples than free parameters is not identifiable", "[fit][identifiability]") {
  const FitSamples five = make_samples({0, 10, 20}, {0.9, -1.0, -2.5}, {0, 15}, {0.0, 0.4});
  try {
    (void)fit(gem8(), five);
    FAIL("no FitError");
  } catch (const FitError& e) {
    const std::string msg = e.what();
    INFO(msg);
    CHECK(msg.find("not identifiable") != std::string::npos);
    CHECK(msg.find("5 samples for 6 free parameters") != std::string::npos);
    // The message names parameters in the null space.
    bool named = false;
    for (const auto& n : param_names()) named = named || msg.find(n) != std::string::npos;
    CHECK(named);
  }
  // With four parameters fixed the same five samples determine the other two.
  FitOptions o;
  o.fixed[kThetaN0] = 0.9;
  o.fixed[kPsiN0] = 0.0;
  o.fixed[kAlphaY] = 0.0;
  o.fixed[kAlphaZ] = 0.0;
  CHECK_NOTHROW(fit(gem8(), five, o));
  // Six samples, six parameters and no noise given: nothing left to estimate the noise.
  const FitSamples six = make_samples({0, 10, 20}, {0.9, -1.0, -2.5}, {0, 15, 30}, {0.0, 0.4, 1.0});
  CHECK_THROWS_AS(fit(gem8(), six), FitError);
  // No samples at all.
  CHECK_THROWS_AS(fit(gem8(), make_samples({}, {}, {}, {})), FitError);
}

TEST_CASE("a parameter without influence is named as unidentifiable", "[fit][identifiability]") {
  // A rocket without thrust: the misalignment has no effect on the motion.
  Rocket r = rocket_preset("gem8");
  r.thrust_N = 0.0;
  const TwoBodyModel model(r);
  const Synth synth;
  std::mt19937 rng(3);
  try {
    (void)fit(model, synth.make(truth_lsq(), rng, 0.1));
    FAIL("no FitError");
  } catch (const FitError& e) {
    const std::string msg = e.what();
    INFO(msg);
    CHECK(msg.find("alpha_y") != std::string::npos);
    CHECK(msg.find("alpha_z") != std::string::npos);
    CHECK(msg.find("theta_n0") == std::string::npos);
  }
}

TEST_CASE("a yaw-only (or pitch-only) record still determines all six parameters", "[fit][identifiability]") {
  // What is true: the spin turns the bending plane and couples pitch into yaw, so a single
  // channel identifies all six, misalignment included, at a price in precision. Noise-free
  // data at the GEM 8 instants (sigma given as 0.1 mrad for the covariance) must give back the
  // generating values exactly.
  const Synth synth;
  const Params truth = truth_lsq();
  std::mt19937 rng(7);
  const FitSamples both = synth.make(truth, rng, 0.0);
  FitSamples yaw_only = both;
  yaw_only.pitch = ChannelSamples{};
  FitSamples pitch_only = both;
  pitch_only.yaw = ChannelSamples{};
  FitOptions o;
  o.pitch_noise_mrad = 0.1;
  o.yaw_noise_mrad = 0.1;
  const FitResult fb = fit(gem8(), both, o);
  for (const FitSamples* s : {&yaw_only, &pitch_only}) {
    const FitResult f = fit(gem8(), *s, o);
    INFO((s == &yaw_only ? "yaw only" : "pitch only") << ", condition number " << f.condition_number);
    CHECK(f.n_free == 6);
    CHECK(f.condition_number < 1e5);  // well-posed, not merely numerically solvable
    CHECK_FALSE(f.warnings.empty());  // "no pitch/yaw samples"
    for (int j = 0; j < kNumParams; ++j) {
      INFO(param_names()[static_cast<std::size_t>(j)] << ": " << f.value(j) << " +- " << f.sigma(j));
      CHECK(f.value(j) == Approx(truth(j)).margin(1e-6 * f.sigma(j)));
      CHECK(f.sigma(j) > fb.sigma(j));
    }
  }
  // The missing channel's own EOG angle is the worst determined.
  const FitResult fy = fit(gem8(), yaw_only, o);
  CHECK(fy.sigma(kThetaN0) > 3.0 * fb.sigma(kThetaN0));
}

TEST_CASE("an ill-conditioned record is flagged", "[fit][identifiability]") {
  // Twelve yaw samples within the first 2.2 ms: one channel, far too short a window to tell
  // six influence shapes apart, yet not exactly rank-deficient.
  std::vector<double> t, vy;
  for (int i = 0; i < 12; ++i) t.push_back(0.2 * i);
  const Params truth = truth_lsq();
  for (double ti : t) vy.push_back(gem8().nose_angles(to_si(truth), ti / 1000.0).yaw_rad * 1000.0);
  FitOptions o;
  o.yaw_noise_mrad = 0.1;
  // The sampling rule would refuse this record outright (one channel over 2.2 ms); switched
  // off here so that the conditioning check itself is seen.
  o.limits.require_bending_period = false;
  // Its sigmas (theta_n0 ~5e5 mrad) are beyond any physical value: with the default limits it
  // is refused, naming the undetermined parameters.
  CHECK_THROWS_WITH(fit(gem8(), make_samples({}, {}, t, vy), o),
                    Catch::Contains("do not determine theta_n0") && Catch::Contains("fix them to known values"));
  o.limits.max_angle_sigma_mrad = std::numeric_limits<double>::infinity();
  o.limits.max_rate_sigma_mrad_s = std::numeric_limits<double>::infinity();
  const FitResult f = fit(gem8(), make_samples({}, {}, t, vy), o);
  INFO("condition number " << f.condition_number);
  CHECK(f.condition_number > 1e8);
  CHECK(f.condition_number < 1e12);
  bool warned = false;
  for (const auto& w : f.warnings) warned = warned || w.find("ill-conditioned") != std::string::npos;
  CHECK(warned);
  // Six samples within 50 microseconds: numerically rank-deficient, a FitError.
  std::vector<double> t2, v2;
  for (int i = 0; i < 6; ++i) t2.push_back(0.01 * i);
  for (double ti : t2) v2.push_back(gem8().nose_angles(to_si(truth), ti / 1000.0).yaw_rad * 1000.0);
  CHECK_THROWS_AS(fit(gem8(), make_samples({}, {}, t2, v2), o), FitError);
}

TEST_CASE("a record shorter than one bending period is refused with a one-line reason", "[fit][identifiability]") {
  // Issue 14's record: one channel, 7 samples over 6 ms. GEM 8's slowest bending whirl is
  // 92.6 Hz seen from the ground (docs/fitting.md §5), a period of 10.8 ms.
  std::vector<double> t, v;
  for (int i = 0; i < 7; ++i) {
    t.push_back(i);
    v.push_back(i + 1.0);
  }
  const FitSamples s = make_samples(t, v, {}, {});
  for (int run = 0; run < 3; ++run) {  // the same answer every time
    try {
      (void)fit(gem8(), s);
      FAIL("no FitError");
    } catch (const FitError& e) {
      CHECK(std::string(e.what()) ==
            "7 pitch samples over 6 ms cannot determine 6 parameters: the record is shorter than one bending "
            "period (10.8 ms)");
    }
  }
  // The same record with the noise given, or with both channels, is refused for the same reason.
  FitOptions o;
  o.pitch_noise_mrad = 0.1;
  o.yaw_noise_mrad = 0.1;
  CHECK_THROWS_WITH(fit(gem8(), s, o), Catch::Contains("shorter than one bending period"));
  CHECK_THROWS_WITH(fit(gem8(), make_samples(t, v, t, v)),
                    Catch::Contains("7 pitch and 7 yaw samples over 6 ms cannot determine 6 parameters"));
}

TEST_CASE("a single channel shorter than one spin period is refused", "[fit][identifiability]") {
  // 21 yaw samples over 20 ms: two bending periods, but less than the 33.3 ms of one turn of
  // the 30 Hz spin (GEM 8: 188.5 rad/s), which is what carries pitch information into yaw.
  std::vector<double> t, v;
  const Params truth = truth_lsq();
  for (int i = 0; i <= 20; ++i) {
    t.push_back(i);
    v.push_back(gem8().nose_angles(to_si(truth), i / 1000.0).yaw_rad * 1000.0);
  }
  FitOptions o;
  o.pitch_noise_mrad = 0.1;
  o.yaw_noise_mrad = 0.1;
  CHECK_THROWS_WITH(fit(gem8(), make_samples({}, {}, t, v), o),
                    Catch::Contains("21 yaw samples over 20 ms cannot determine 6 parameters") &&
                        Catch::Contains("spin period (33.3 ms)"));
  // Both channels over the same 20 ms pass the sampling rule.
  CHECK_NOTHROW(check_sampling(gem8(), make_samples(t, v, t, v), o));
}

TEST_CASE("a noise estimate needs at least three residual degrees of freedom", "[fit][identifiability]") {
  const Synth synth;
  std::mt19937 rng(11);
  const FitSamples full = synth.make(truth_lsq(), rng, 0.1);
  // 8 samples (4 pitch, 4 yaw spread over the record): 2 residual degrees of freedom.
  FitSamples few;
  for (int i = 0; i < 4; ++i) {
    for (auto [from, to] : {std::pair{&full.pitch, &few.pitch}, std::pair{&full.yaw, &few.yaw}}) {
      const auto k = static_cast<std::size_t>(i * 6);
      to->t_s.push_back(from->t_s[k]);
      to->time_ms.push_back(from->time_ms[k]);
      to->value_mrad.push_back(from->value_mrad[k]);
      to->line.push_back(0);
    }
  }
  CHECK_THROWS_WITH(fit(gem8(), few), Catch::Contains("leave 2 residual degrees of freedom"));
  FitOptions given;  // with both noises given nothing is estimated: the record is usable
  given.pitch_noise_mrad = 0.1;
  given.yaw_noise_mrad = 0.1;
  CHECK_NOTHROW(fit(gem8(), few, given));
}

TEST_CASE("a pitch-only record with few residuals estimates its noise from its own residuals", "[fit][identifiability]") {
  // Regression of issue 14: a channel too short for its own estimate took the other channel's
  // noise, which was never given (an uninitialised read). 10 pitch samples over 200 ms leave
  // 4 degrees of freedom in all but fewer than 4 for the channel's leverage-corrected share
  // would pool; here the only channel's estimate must be sqrt(sum e^2 / (N - 6)).
  const Synth synth;
  std::mt19937 rng(5);
  const FitSamples full = synth.make(truth_lsq(), rng, 0.1);
  FitSamples s;
  for (std::size_t k = 0; k < full.pitch.size(); k += 2) {
    s.pitch.t_s.push_back(full.pitch.t_s[k]);
    s.pitch.time_ms.push_back(full.pitch.time_ms[k]);
    s.pitch.value_mrad.push_back(full.pitch.value_mrad[k]);
    s.pitch.line.push_back(0);
  }
  REQUIRE(s.pitch.size() >= 9);
  FitOptions o;
  o.min_channel_dof = 1e9;  // force the pooled branch
  const FitResult a = fit(gem8(), s, o);
  const FitResult b = fit(gem8(), s, o);
  double ss = 0.0;
  // The first pass is unweighted; its residuals give the estimate. The refit with weight
  // 1/sigma on one channel has the same minimiser, hence the same residuals.
  for (double e : a.pitch.residual_mrad) ss += e * e;
  const double expected = std::sqrt(ss / static_cast<double>(a.n_samples - 6));
  CHECK(a.pitch.noise_source == NoiseSource::kPooled);
  CHECK(a.pitch.noise_mrad == Approx(expected).epsilon(1e-9));
  CHECK(a.pitch.noise_mrad == b.pitch.noise_mrad);
  for (int j = 0; j < kNumParams; ++j) CHECK(a.value(j) == b.value(j));
}

TEST_CASE("a parameter whose 1-sigma exceeds any physical value is named", "[fit][identifiability]") {
  // A rocket with a millionth of GEM 8's thrust: the misalignment still has a column, well
  // conditioned after scaling, but its 1-sigma is ~1e6 times the 0.6 mrad of GEM 8.
  Rocket r = rocket_preset("gem8");
  r.thrust_N *= 1e-6;
  const TwoBodyModel model(r);
  const Synth synth;
  std::mt19937 rng(3);
  try {
    (void)fit(model, synth.make(truth_lsq(), rng, 0.1));
    FAIL("no FitError");
  } catch (const FitError& e) {
    const std::string msg = e.what();
    INFO(msg);
    CHECK(msg.find("do not determine alpha_y") != std::string::npos);
    CHECK(msg.find("alpha_z") != std::string::npos);
    CHECK(msg.find("1-sigma") != std::string::npos);
    CHECK(msg.find("fix them to known values") != std::string::npos);  // the remedy, in no front end's words
    CHECK(msg.find("theta_n0") == std::string::npos);
  }
  FitOptions o;
  o.fixed[kAlphaY] = 0.0;
  o.fixed[kAlphaZ] = 0.0;
  CHECK_NOTHROW(fit(model, synth.make(truth_lsq(), rng, 0.1), o));
}

TEST_CASE("times are taken relative to t_eog and the window applies after EOG", "[fit]") {
  LeverRecord rec = read_lever_csv(dataset("lever.csv"));
  const FitResult ref = fit(gem8(), select_samples(rec));
  for (double& t : rec.pitch.time_ms) t += 1234.5;
  for (double& t : rec.yaw.time_ms) t += 1234.5;
  rec.t_eog_ms = 1234.5;
  const FitResult shifted = fit(gem8(), select_samples(rec));
  for (int j = 0; j < kNumParams; ++j) CHECK(shifted.value(j) == Approx(ref.value(j)).margin(1e-6 * (1 + std::abs(ref.value(j)))));
  const FitSamples w = select_samples(rec, 100.0);
  for (double t : w.pitch.t_s) CHECK(t <= 0.1 + 1e-12);
  CHECK(w.pitch.size() == 12);
  CHECK(w.yaw.size() == 13);
}

TEST_CASE("coloured residuals: the Morelli-Klein correction", "[fit][coloured]") {
  // An unmodelled sinusoid in both channels (independent random phases per realization), with
  // the optical lever's noise known (0.1 mrad, as from a calibration). Over 300 realizations
  // compare the mean white and coloured-corrected sigmas with the empirical spread.
  const Synth synth;
  const Params truth = truth_lsq();
  struct Outcome {
    Params spread, white, coloured, headline;
    int rejected = 0;
  };
  auto run = [&](double freq_hz, double amplitude) {
    std::mt19937 rng(4242);
    std::uniform_real_distribution<double> phase(0.0, 2.0 * std::numbers::pi);
    FitOptions o;
    o.pitch_noise_mrad = 0.1;
    o.yaw_noise_mrad = 0.1;
    const int runs = 300;
    Params sum = Params::Zero(), sum2 = Params::Zero();
    Outcome out;
    out.white.setZero();
    out.coloured.setZero();
    out.headline.setZero();
    for (int r = 0; r < runs; ++r) {
      FitSamples s = synth.make(truth, rng, 0.1);
      const double pp = phase(rng), py = phase(rng);
      for (std::size_t i = 0; i < s.pitch.size(); ++i)
        s.pitch.value_mrad[i] += amplitude * std::sin(2.0 * std::numbers::pi * freq_hz * s.pitch.t_s[i] + pp);
      for (std::size_t i = 0; i < s.yaw.size(); ++i)
        s.yaw.value_mrad[i] += amplitude * std::sin(2.0 * std::numbers::pi * freq_hz * s.yaw.t_s[i] + py);
      const FitResult f = fit(gem8(), s, o);
      const Params e = f.value - truth;
      sum += e;
      sum2 += e.cwiseProduct(e);
      out.white += f.sigma_white / runs;
      out.coloured += f.sigma_coloured / runs;
      out.headline += f.sigma / runs;
      out.rejected += f.coloured_headline ? 1 : 0;
    }
    for (int j = 0; j < kNumParams; ++j) out.spread(j) = std::sqrt(sum2(j) / runs - std::pow(sum(j) / runs, 2));
    return out;
  };

  SECTION("40 Hz: the correction is larger than the white sigma and never optimistic") {
    const Outcome o = run(40.0, 0.2);
    CHECK(o.rejected > 100);  // the whiteness test notices the disturbance
    int white_optimistic = 0;
    for (int j = 0; j < kNumParams; ++j) {
      INFO(param_names()[static_cast<std::size_t>(j)] << ": spread " << o.spread(j) << " white " << o.white(j)
                                                       << " coloured " << o.coloured(j));
      CHECK(o.coloured(j) > o.white(j));
      CHECK(o.coloured(j) > 0.95 * o.spread(j));  // never optimistic
      white_optimistic += o.white(j) < 0.95 * o.spread(j) ? 1 : 0;
    }
    CHECK(white_optimistic >= 4);  // the white sigma from the known noise is too small
    // What is also true (docs/fitting.md): with ~7 ms irregular sampling the index-lag
    // autocorrelation of a 40 Hz line is washed out, so the correction is conservative, about
    // 1.3-1.8 times the spread, not closer to it than the white sigma.
  }

  SECTION("5 Hz (slow, unmodelled coning): the correction is larger and closer to the spread") {
    const Outcome o = run(5.0, 0.2);
    CHECK(o.rejected > 250);
    for (int j = 0; j < kNumParams; ++j) {
      INFO(param_names()[static_cast<std::size_t>(j)] << ": spread " << o.spread(j) << " white " << o.white(j)
                                                       << " coloured " << o.coloured(j));
      CHECK(o.coloured(j) > o.white(j));
      CHECK(std::abs(o.coloured(j) - o.spread(j)) < std::abs(o.white(j) - o.spread(j)));
      CHECK(std::abs(o.headline(j) - o.spread(j)) < std::abs(o.white(j) - o.spread(j)));
    }
  }
}

TEST_CASE("white residuals pass the whiteness test at about its size", "[fit][coloured]") {
  const Synth synth;
  std::mt19937 rng(5);
  int rejected = 0;
  const int runs = 200;
  for (int r = 0; r < runs; ++r) rejected += fit(gem8(), synth.make(truth_lsq(), rng, 0.1)).coloured_headline ? 1 : 0;
  INFO("rejected " << rejected << " of " << runs);
  CHECK(rejected < 0.12 * runs);  // nominal 5%; residuals of a fit are slightly correlated
}

TEST_CASE("parse_loss and parse_fix", "[fit][cli]") {
  CHECK(parse_loss("huber:0.3").kind == LossKind::kHuber);
  CHECK(parse_loss("huber:0.3").scale_mrad == 0.3);
  CHECK(parse_loss("cauchy:1e-1").scale_mrad == 0.1);
  CHECK(parse_loss("none").kind == LossKind::kSquared);
  CHECK_THROWS_AS(parse_loss("huber"), std::invalid_argument);
  CHECK_THROWS_AS(parse_loss("huber:-1"), std::invalid_argument);
  CHECK_THROWS_AS(parse_loss("huber:x"), std::invalid_argument);
  CHECK_THROWS_AS(parse_loss("tukey:1"), std::invalid_argument);
  CHECK(parse_fix("alpha_z=3.214") == std::pair<int, double>(kAlphaZ, 3.214));
  CHECK(parse_fix("theta_rate_n0=-387").second == -387.0);
  CHECK_THROWS_AS(parse_fix("alpha=1"), std::invalid_argument);
  CHECK_THROWS_AS(parse_fix("alpha_z"), std::invalid_argument);
  CHECK_THROWS_AS(parse_fix("alpha_z=1x"), std::invalid_argument);
  CHECK_THROWS_AS(parse_fix("alpha_z=nan"), std::invalid_argument);
}

TEST_CASE("chi-square tail and Student t quantile", "[fit][stats]") {
  CHECK(stats::chi2_sf(3.841458820694124, 1) == Approx(0.05).epsilon(1e-9));
  CHECK(stats::chi2_sf(18.307038053275146, 10) == Approx(0.05).epsilon(1e-9));
  CHECK(stats::t95(41) == Approx(2.0195409704).epsilon(1e-8));
  CHECK(stats::t95(0) == Approx(1.959963985).epsilon(1e-8));
}

TEST_CASE("a 10,000-sample record: estimates within 3 sigma of the truth, sigmas at the Cramer-Rao bound", "[fit][scaling]") {
  // 10,000 samples per channel over 250 ms (40 kHz), closed-form truth, noise 0.1 mrad given.
  // The Cramer-Rao bound is computed here from a central finite-difference Jacobian of
  // TwoBodyModel::nose_angles (one instant at a time), not from the influence matrix the fit
  // uses: F = J'J / sigma^2, bound = sqrt(diag(F^-1)).
  const int n = 10000;
  const double sigma = 0.1;
  const Params truth = truth_lsq();
  std::vector<double> t_ms(n), vp(n), vy(n);
  std::mt19937 rng(2024);
  std::normal_distribution<double> noise(0.0, sigma);
  Eigen::MatrixXd J(2 * n, kNumParams);
  const Params step = Params::Constant(1e-3);
  for (int i = 0; i < n; ++i) {
    t_ms[static_cast<std::size_t>(i)] = 250.0 * i / (n - 1);
    const double t_s = t_ms[static_cast<std::size_t>(i)] / 1000.0;
    const NoseAngles a = gem8().nose_angles(to_si(truth), t_s);
    vp[static_cast<std::size_t>(i)] = a.pitch_rad * 1000.0 + noise(rng);
    vy[static_cast<std::size_t>(i)] = a.yaw_rad * 1000.0 + noise(rng);
    for (int j = 0; j < kNumParams; ++j) {
      Params up = truth, down = truth;
      up(j) += step(j);
      down(j) -= step(j);
      const NoseAngles au = gem8().nose_angles(to_si(up), t_s), ad = gem8().nose_angles(to_si(down), t_s);
      J(i, j) = (au.pitch_rad - ad.pitch_rad) * 1000.0 / (2.0 * step(j));
      J(n + i, j) = (au.yaw_rad - ad.yaw_rad) * 1000.0 / (2.0 * step(j));
    }
  }
  const Eigen::MatrixXd F = J.transpose() * J / (sigma * sigma);
  const Eigen::VectorXd bound = F.inverse().diagonal().cwiseSqrt();
  FitOptions o;
  o.pitch_noise_mrad = sigma;
  o.yaw_noise_mrad = sigma;
  const FitResult f = fit(gem8(), make_samples(t_ms, vp, t_ms, vy), o);
  REQUIRE(f.n_samples == 2 * n);
  for (int j = 0; j < kNumParams; ++j) {
    INFO(param_names()[static_cast<std::size_t>(j)] << ": " << f.value(j) << " +- " << f.sigma_white(j) << " truth "
                                                     << truth(j) << " Cramer-Rao " << bound(j));
    CHECK(std::abs(f.value(j) - truth(j)) < 3.0 * f.sigma_white(j));
    CHECK(f.sigma_white(j) == Approx(bound(j)).epsilon(1e-4));
  }
}

TEST_CASE("every reported covariance is symmetric and positive semi-definite, coloured ones included", "[fit][coloured]") {
  // Records the numeric fuzzer found (tests/fuzz/degenerate/finding-*.csv): with rectangular
  // lag truncation their coloured covariance had a negative eigenvalue. A covariance is PSD
  // by definition, whatever the estimator; the eigenvalues are taken of the correlation
  // matrix so that mrad and mrad/s scales cannot hide a negative direction.
  const TwoBodyModel model(rocket_preset("gem8"));
  for (const char* name : {"finding-pitch-only-long-spacing.csv", "finding-pitch-only-12-samples.csv"}) {
    CAPTURE(name);
    const LeverRecord record = read_lever_csv(std::string(LEVER_SOURCE_DIR) + "/tests/fuzz/degenerate/" + name);
    FitResult f;
    try {
      f = fit(model, select_samples(record));
    } catch (const FitError&) {
      continue;  // refused by the identifiability rule: no numbers, nothing to check
    }
    for (const Matrix6* c : {&f.covariance, &f.cov_coloured, &f.cov_white}) {
      CHECK((*c - c->transpose()).norm() <= 1e-12 * c->norm());
      Params d = Params::Zero();
      for (int j = 0; j < kNumParams; ++j) d(j) = (*c)(j, j) > 0.0 ? 1.0 / std::sqrt((*c)(j, j)) : 0.0;
      const Matrix6 corr = d.asDiagonal() * (*c) * d.asDiagonal();
      const Eigen::SelfAdjointEigenSolver<Matrix6> eig(0.5 * (corr + corr.transpose()));
      CHECK(eig.eigenvalues().minCoeff() >= -1e-10);
    }
    for (int j = 0; j < kNumParams; ++j) CHECK(f.sigma(j) == Approx(std::sqrt(f.covariance(j, j))).epsilon(1e-12));
  }
}
