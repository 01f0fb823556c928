// Tests of the automatic graphical method (module graphical): its accuracy on the GEM 8 files
// as documented in docs/fitting.md, exactness on noise-free model data (the reading-to-parameter
// map must be the model's own), honesty of its sigmas, and the physics of its readings.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>
#include <string>

#include "lever/errors.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/estimation/graphical.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/report/report.hpp"
#include "lever/model/rocket.hpp"
#include "support/paper_values.hpp"

using namespace lever;

namespace {

// Generating values, datasets/gem8/README.md (first table).
Params truth_of(const std::string& file) {
  return file == "lever.csv" ? test::paper_gem8_lsq_display() : test::paper_gem8_graphical_display();
}

// Documented accuracy (docs/fitting.md, "Graphical method: accuracy"): the noise-induced
// 1-sigma of the graphical estimates on the GEM 8 sampling with the files' noise.
Params documented_sigma() {
  Params s;
  s << 0.055, 0.061, 24.7, 21.2, 1.26, 1.47;
  return s;
}

const TwoBodyModel& gem8() {
  static const TwoBodyModel model(rocket_preset("gem8"));
  return model;
}

std::string dataset(const std::string& name) { return std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/" + name; }

FitSamples noise_free(const Params& truth, double sigma, std::mt19937* rng) {
  const LeverRecord r = read_lever_csv(dataset("lever.csv"));
  std::normal_distribution<double> noise(0.0, sigma);
  std::vector<double> vp, vy;
  for (double t : r.pitch.time_ms) {
    vp.push_back(gem8().nose_angles(to_si(truth), t / 1000.0).pitch_rad * 1000.0 + (rng ? noise(*rng) : 0.0));
  }
  for (double t : r.yaw.time_ms) {
    vy.push_back(gem8().nose_angles(to_si(truth), t / 1000.0).yaw_rad * 1000.0 + (rng ? noise(*rng) : 0.0));
  }
  return make_samples(r.pitch.time_ms, vp, r.yaw.time_ms, vy);
}

}  // namespace

TEST_CASE("graphical method on the GEM 8 files is within its documented accuracy", "[graphical][gem8]") {
  for (const std::string file : {"lever.csv", "lever-graphical.csv"}) {
    const GraphicalResult g = graphical(gem8(), select_samples(read_lever_csv(dataset(file))));
    const Params truth = truth_of(file);
    INFO(file);
    CHECK(g.readings.size() == 8);
    CHECK(g.noise_mrad == Approx(0.10).epsilon(0.2));
    for (int j = 0; j < kNumParams; ++j) {
      INFO(param_names()[static_cast<std::size_t>(j)] << ": " << g.value(j) << " +- " << g.sigma(j) << " truth "
                                                       << truth(j));
      CHECK(g.sigma(j) == Approx(documented_sigma()(j)).epsilon(0.05));
      CHECK(std::abs(g.value(j) - truth(j)) < 3.0 * g.sigma(j));
    }
    // It is the cruder method: every sigma at least that of least squares (README table).
    const FitResult f = fit(gem8(), select_samples(read_lever_csv(dataset(file))));
    for (int j = 0; j < kNumParams; ++j) CHECK(g.sigma(j) > f.sigma(j));
  }
}

TEST_CASE("graphical method is exact on noise-free model data", "[graphical]") {
  // Any error in the reading operator, the curve basis or the model map shows up here.
  for (const Params& truth : {truth_of("lever.csv"), truth_of("lever-graphical.csv")}) {
    const FitSamples s = noise_free(truth, 0.0, nullptr);
    for (const EogReading reading : {EogReading::kCurve, EogReading::kLocalLine}) {
      GraphicalOptions o;
      o.eog_reading = reading;
      const GraphicalResult g = graphical(gem8(), s, o);
      for (int j = 0; j < kNumParams; ++j) {
        INFO(param_names()[static_cast<std::size_t>(j)] << " reading " << static_cast<int>(reading));
        CHECK(g.value(j) == Approx(truth(j)).margin(1e-6 * (1.0 + std::abs(truth(j)))));
      }
    }
  }
}

TEST_CASE("graphical readings: what the plot shows", "[graphical]") {
  const Params truth = truth_of("lever.csv");
  const FitSamples s = noise_free(truth, 0.0, nullptr);
  const GraphicalResult g = graphical(gem8(), s);
  auto reading = [&](const std::string& name) {
    for (const Reading& r : g.readings) {
      if (r.name == name) return r.value;
    }
    FAIL("no reading " << name);
    return 0.0;
  };
  // The curve through the data reads the EOG angles and rates directly (they are its value and
  // slope at t = 0; the spin wobble of the misalignment starts from zero slope, so only small
  // departures).
  CHECK(reading("pitch_angle_eog") == Approx(truth(kThetaN0)).margin(0.01));
  CHECK(reading("yaw_angle_eog") == Approx(truth(kPsiN0)).margin(0.01));
  CHECK(reading("pitch_rate_eog") == Approx(truth(kThetaRateN0)).epsilon(0.05));
  CHECK(reading("yaw_rate_eog") == Approx(truth(kPsiRateN0)).epsilon(0.05));
  // The mean rate (bending averaged out) is the vibration-induced rate C * nose rate plus the
  // misalignment's drift of the mean axis (report.hpp, misalignment_rate_map).
  const double C = gem8().precession_share();
  const Eigen::Matrix2d A = misalignment_rate_map(gem8());
  const Eigen::Vector2d drift = A * Eigen::Vector2d(truth(kAlphaY), truth(kAlphaZ));
  CHECK(reading("pitch_mean_rate") == Approx(C * truth(kThetaRateN0) + drift(0)).epsilon(0.05));
  CHECK(reading("yaw_mean_rate") == Approx(C * truth(kPsiRateN0) + drift(1)).epsilon(0.05));

  // The paper-style local straight line through the first 20 ms cannot see the 93 Hz bending
  // with ~7 ms sampling (pitch has two samples there): its "EOG rate" is closer to the mean rate
  // than to the nose rate. The model map corrects this (previous test), the raw reading does not.
  GraphicalOptions local;
  local.eog_reading = EogReading::kLocalLine;
  const GraphicalResult gl = graphical(gem8(), s, local);
  CHECK(std::abs(gl.readings[2].value) < 0.5 * std::abs(truth(kThetaRateN0)));
}

TEST_CASE("graphical sigmas are honest over 200 noise realizations", "[graphical][montecarlo]") {
  const Params truth = truth_of("lever.csv");
  std::mt19937 rng(77);
  const int runs = 200;
  Params sum = Params::Zero(), sum2 = Params::Zero(), sig = Params::Zero();
  for (int r = 0; r < runs; ++r) {
    const GraphicalResult g = graphical(gem8(), noise_free(truth, 0.1, &rng));
    const Params e = g.value - truth;
    sum += e;
    sum2 += e.cwiseProduct(e);
    sig += g.sigma / runs;
  }
  for (int j = 0; j < kNumParams; ++j) {
    const double mean = sum(j) / runs;
    const double sd = std::sqrt((sum2(j) - runs * mean * mean) / (runs - 1));
    INFO(param_names()[static_cast<std::size_t>(j)] << ": spread " << sd << " reported " << sig(j));
    CHECK(sd == Approx(sig(j)).epsilon(0.15));
    CHECK(std::abs(mean) < 0.25 * sig(j));
  }
}

TEST_CASE("graphical method: fixed parameters and too-short records", "[graphical]") {
  const FitSamples s = select_samples(read_lever_csv(dataset("lever.csv")));
  GraphicalOptions o;
  o.fixed[kAlphaY] = 0.685;
  o.fixed[kAlphaZ] = 3.214;
  const GraphicalResult g = graphical(gem8(), s, o);
  CHECK(g.value(kAlphaY) == 0.685);
  CHECK(g.sigma(kAlphaZ) == 0.0);
  const GraphicalResult gf = graphical(gem8(), s);
  CHECK(g.sigma(kThetaRateN0) < gf.sigma(kThetaRateN0));

  const FitSamples shortrec = select_samples(read_lever_csv(dataset("lever.csv")), 40.0);
  CHECK_THROWS_AS(graphical(gem8(), shortrec), FitError);  // 12 samples for 12 curve terms
  FitSamples one_channel = s;
  one_channel.yaw = ChannelSamples{};
  CHECK_THROWS_AS(graphical(gem8(), one_channel), FitError);
}
