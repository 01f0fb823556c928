// Rocket tolerances (docs/tolerances.md): the rocket file's [tolerance] table, and their
// linearised propagation into the estimates and the mallaunch rate, checked against a Monte
// Carlo over the rocket that refits the same record with each drawn rocket.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "lever/errors.hpp"
#include "lever/estimation/tolerance.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/rocket_factors.hpp"
#include "lever/estimation/plan.hpp"
#include "lever/report/flight.hpp"
#include "lever/report/report_json.hpp"

#include "support/gem8_toml.hpp"

using namespace lever;

namespace {

using lever::test::kGem8Toml;

std::string error_of(const std::string& text) {
  try {
    (void)parse_rocket_toml(text, "r.toml");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

/// GEM 8 with a joint-stiffness tolerance and one tolerance for each of the four inertias
/// (the acceptance case: 5% and 2%).
Rocket toleranced_gem8(double stiffness = 0.05, double inertia = 0.02) {
  Rocket r = rocket_preset("gem8");
  r.tolerance[static_cast<std::size_t>(rocket_factor_index("joint_stiffness"))] = stiffness;  // 0: exact
  for (const char* name : {"body1_axial_inertia", "body1_transverse_inertia", "body2_axial_inertia",
                           "body2_transverse_inertia"}) {
    r.tolerance[static_cast<std::size_t>(rocket_factor_index(name))] = inertia;
  }
  return r;
}

/// The spread over `draws` rockets drawn from the tolerances of `rocket` (independent
/// Gaussians) of |omega'| and of the six estimates, each draw refitting `samples` with fixed
/// weights: sigma(rocket) without any derivative or linearisation.
struct MonteCarlo {
  double rate_sigma = 0.0;
  Params sigma = Params::Zero();
};
MonteCarlo monte_carlo(const Rocket& rocket, const FitSamples& samples, double pitch_noise, double yaw_noise, int draws,
                       std::uint64_t seed) {
  FitOptions fixed_weights;
  fixed_weights.pitch_noise_mrad = pitch_noise;
  fixed_weights.yaw_noise_mrad = yaw_noise;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> z(0.0, 1.0);
  double sum = 0.0, sum2 = 0.0;
  Params psum = Params::Zero(), psum2 = Params::Zero();
  for (int d = 0; d < draws; ++d) {
    Rocket drawn = rocket;
    for (int i = 0; i < kNumRocketFactors; ++i) {
      const double tol = rocket.tolerance[static_cast<std::size_t>(i)];
      if (tol > 0.0) drawn = scale_rocket_factor(drawn, i, 1.0 + tol * z(rng));
    }
    const TwoBodyModel model(drawn);
    const FitResult f = fit(model, samples, fixed_weights);
    const double rate = mallaunch(model, f.value, f.covariance, Eigen::Matrix2d::Zero()).magnitude_mrad_s;
    sum += rate;
    sum2 += rate * rate;
    psum += f.value;
    psum2 += f.value.cwiseProduct(f.value);
  }
  MonteCarlo mc;
  const double mean = sum / draws;
  mc.rate_sigma = std::sqrt((sum2 - draws * mean * mean) / (draws - 1));
  const Params pm = psum / draws;
  mc.sigma = ((psum2 - draws * pm.cwiseProduct(pm)) / (draws - 1)).cwiseSqrt();
  return mc;
}

}  // namespace

TEST_CASE("rocket factors name every model property and scale only theirs", "[tolerance]") {
  const Rocket r = rocket_preset("gem8");
  REQUIRE(rocket_factor_names().size() == static_cast<std::size_t>(kNumRocketFactors));
  REQUIRE(rocket_factor_index("joint_stiffness") >= 0);
  REQUIRE(rocket_factor_index("radius") == -1);
  const Rocket k = scale_rocket_factor(r, rocket_factor_index("joint_stiffness"), 1.01);
  CHECK(k.stiffness_N_m_per_rad == Approx(1.01 * 1.491e6).epsilon(1e-15));
  CHECK(k.damping_N_m_s_per_rad == r.damping_N_m_s_per_rad);
  const Rocket j2 = scale_rocket_factor(r, rocket_factor_index("body2_transverse_inertia"), 0.98);
  CHECK(j2.body2.transverse_inertia_kg_m2 == Approx(0.98 * 5.088));
  CHECK(j2.body1.transverse_inertia_kg_m2 == r.body1.transverse_inertia_kg_m2);
  // Each factor moves exactly one number of the rocket.
  for (int i = 0; i < kNumRocketFactors; ++i) {
    const Rocket s = scale_rocket_factor(r, i, 2.0);
    int changed = 0;
    for (int k2 = 0; k2 < kNumRocketFactors; ++k2) changed += rocket_factor_value(s, k2) != rocket_factor_value(r, k2);
    CHECK(changed == 1);
    CHECK(rocket_factor_value(s, i) == 2.0 * rocket_factor_value(r, i));
  }
}

TEST_CASE("the rocket file's [tolerance] table is optional and checked key by key", "[tolerance]") {
  const Rocket plain = parse_rocket_toml(kGem8Toml, "plain.toml");
  CHECK_FALSE(has_tolerances(plain));
  const Rocket tol = parse_rocket_toml(kGem8Toml + "[tolerance]\njoint_stiffness = 0.05\nbody1_mass = 0.01\n", "t.toml");
  CHECK(tol.tolerance[static_cast<std::size_t>(rocket_factor_index("joint_stiffness"))] == 0.05);
  CHECK(tol.tolerance[static_cast<std::size_t>(rocket_factor_index("body1_mass"))] == 0.01);
  CHECK(tol.tolerance[static_cast<std::size_t>(rocket_factor_index("joint_damping"))] == 0.0);
  CHECK(tol.stiffness_N_m_per_rad == plain.stiffness_N_m_per_rad);

  const std::string typo = error_of(kGem8Toml + "[tolerance]\njoint_stifness = 0.05\n");
  CHECK(typo.find("r.toml:23:") != std::string::npos);
  CHECK(typo.find("tolerance.joint_stifness is not a rocket factor") != std::string::npos);
  CHECK(error_of(kGem8Toml + "[tolerance]\nthrust = -0.1\n").find("[0, 1)") != std::string::npos);
  CHECK(error_of(kGem8Toml + "[tolerance]\nthrust = 1.5\n").find("r.toml:23:") != std::string::npos);
  CHECK(error_of(kGem8Toml + "[tolerance]\nthrust = \"5%\"\n").find("must be a number") != std::string::npos);
  CHECK(error_of("tolerance = 3\n" + kGem8Toml).find("tolerance must be a table") != std::string::npos);
  CHECK(error_of(kGem8Toml + "[tolerance]\nspin_rate = nan\n").find("[0, 1)") != std::string::npos);
}

TEST_CASE("without tolerances sigma(rocket) is zero and the combined sigma is the data's", "[tolerance]") {
  const Report r = fit_flight_file(LEVER_SOURCE_DIR "/datasets/gem8/lever.csv", "gem8", {});
  REQUIRE(r.rocket_uncertainty);
  CHECK(r.rocket_uncertainty->factors.empty());
  CHECK(r.rocket_uncertainty->dominant.empty());
  CHECK(r.rocket_uncertainty->rate_sigma_rocket_mrad_s == 0.0);
  CHECK(r.rocket_uncertainty->rate_sigma_combined_mrad_s == r.mallaunch().sigma_mrad_s);
  for (int j = 0; j < kNumParams; ++j) CHECK(r.rocket_uncertainty->sigma_combined(j) == r.sigma()(j));
}

TEST_CASE("linearised sigma(rocket) agrees with a 2000-draw Monte Carlo over GEM 8's tolerances", "[tolerance]") {
  // Each draw is a rocket from the tolerances, and the same record is refitted with it (same
  // weights): the spread of |omega'| and of the rates over the draws is sigma(rocket) without
  // any linearisation (the Monte Carlo's own standard error at 2000 draws is 1.6%).
  const LeverRecord record = read_lever_csv(LEVER_SOURCE_DIR "/datasets/gem8/lever.csv");
  SECTION("0.1% stiffness, 0.05% inertias: within 10%, |omega'| and both rates") {
    const Rocket rocket = toleranced_gem8(0.001, 0.0005);
    const Report report = fit_flight(record, rocket, "gem8+tolerances", {});
    const RocketUncertainty& u = *report.rocket_uncertainty;
    REQUIRE(u.factors.size() == 5);
    CHECK(u.dominant == "joint_stiffness");
    CHECK(u.rate_sigma_combined_mrad_s == Approx(std::hypot(u.rate_sigma_data_mrad_s, u.rate_sigma_rocket_mrad_s)));
    const MonteCarlo mc = monte_carlo(rocket, select_samples(record), report.least_squares->pitch.noise_mrad,
                                      report.least_squares->yaw.noise_mrad, 2000, 20261223);
    INFO("Monte Carlo sigma(|omega'|) " << mc.rate_sigma << " mrad/s, linearised " << u.rate_sigma_rocket_mrad_s);
    CHECK(u.rate_sigma_rocket_mrad_s == Approx(mc.rate_sigma).epsilon(0.10));
    for (const int j : {static_cast<int>(kThetaRateN0), static_cast<int>(kPsiRateN0)}) {
      INFO(param_names()[static_cast<std::size_t>(j)] << ": Monte Carlo " << mc.sigma(j) << ", linearised "
                                                      << u.sigma_rocket(j));
      CHECK(u.sigma_rocket(j) == Approx(mc.sigma(j)).epsilon(0.10));
    }
  }
}

TEST_CASE("at 5% stiffness and 2% inertias the tangent fails and sigma(rocket) is the Monte Carlo's", "[tolerance]") {
  // The fit's |omega'| is not straight in the stiffness over a 5% tolerance (the bending phase
  // moves by a good part of a cycle over the record): the first-order sigma is 12% below the
  // spread over drawn rockets (docs/tolerances.md). The tool must see that and report the
  // spread; checked against this file's own Monte Carlo (another generator, another seed).
  const LeverRecord record = read_lever_csv(LEVER_SOURCE_DIR "/datasets/gem8/lever.csv");
  const Rocket rocket = toleranced_gem8(0.05, 0.02);
  const Report report = fit_flight(record, rocket, "gem8+tolerances", {});
  const RocketUncertainty& u = *report.rocket_uncertainty;
  const MonteCarlo mc = monte_carlo(rocket, select_samples(record), report.least_squares->pitch.noise_mrad,
                                    report.least_squares->yaw.noise_mrad, 2000, 20261223);
  INFO("Monte Carlo sigma(|omega'|) " << mc.rate_sigma << " mrad/s; reported " << u.rate_sigma_rocket_mrad_s
                                      << " (" << rocket_sigma_method_name(u.method) << "), first order "
                                      << u.rate_sigma_rocket_linearised_mrad_s);
  CHECK(u.method == RocketSigmaMethod::kMonteCarlo);
  CHECK(u.draws == kRocketDraws);
  CHECK(u.rate_sigma_rocket_mrad_s == Approx(mc.rate_sigma).epsilon(0.10));
  // The first-order figure alone would fail this check: the switch is what makes it pass.
  CHECK_FALSE(u.rate_sigma_rocket_linearised_mrad_s == Approx(mc.rate_sigma).epsilon(0.10));
  for (const int j : {static_cast<int>(kThetaRateN0), static_cast<int>(kPsiRateN0)}) {
    INFO(param_names()[static_cast<std::size_t>(j)] << ": Monte Carlo " << mc.sigma(j) << ", reported " << u.sigma_rocket(j));
    CHECK(u.sigma_rocket(j) == Approx(mc.sigma(j)).epsilon(0.10));
  }
  CHECK(u.rate_sigma_combined_mrad_s == Approx(std::hypot(u.rate_sigma_data_mrad_s, u.rate_sigma_rocket_mrad_s)));
  // The same record, the same bytes: the draws are seeded.
  CHECK(fit_flight(record, rocket, "gem8+tolerances", {}).rocket_uncertainty->rate_sigma_rocket_mrad_s ==
        u.rate_sigma_rocket_mrad_s);
}

TEST_CASE("where the tangent holds (0.01% stiffness) sigma(rocket) stays linearised", "[tolerance]") {
  // The miss grows as s^2 and the first-order sigma as s: at 0.1% stiffness the miss is 13% of
  // the sigma already (the Monte Carlo then takes over), at 0.01% about 1.3%.
  const LeverRecord record = read_lever_csv(LEVER_SOURCE_DIR "/datasets/gem8/lever.csv");
  const Report report = fit_flight(record, toleranced_gem8(0.0001, 0.0), "gem8+tolerances", {});
  const RocketUncertainty& u = *report.rocket_uncertainty;
  INFO("tangent miss " << u.tangent_miss_mrad_s << " of first order " << u.rate_sigma_rocket_linearised_mrad_s);
  CHECK(u.method == RocketSigmaMethod::kLinearised);
  CHECK(u.draws == 0);
  CHECK(u.rate_sigma_rocket_mrad_s == u.rate_sigma_rocket_linearised_mrad_s);
  CHECK(u.tangent_miss_mrad_s < 0.1 * u.rate_sigma_rocket_mrad_s);
}

TEST_CASE("plan propagates the tolerances: Monte Carlo over the rocket on the planned record", "[tolerance][plan]") {
  // The plan's record is noise-free at the assumed state (the paper's GEM 8 estimates) at the
  // shipped instants; 1000 drawn rockets refit it with the planned weights.
  const LeverRecord record = read_lever_csv(LEVER_SOURCE_DIR "/datasets/gem8/lever.csv");
  PlanRequest request;
  // In the linear regime (0.01% on the inertias): at a noise-free record |omega'| moves with the
  // bending frequency (stiffness, transverse inertias) at second order mostly, and already at 1%
  // the Monte Carlo spread is 5 times the linearised sigma (docs/tolerances.md).
  request.rocket = toleranced_gem8(0.0, 0.0001);
  request.rocket_name = "gem8";
  std::vector<double> pitch_ms, yaw_ms;
  plan_instants(record, pitch_ms, yaw_ms);
  request.pitch_times_ms = pitch_ms;
  request.yaw_times_ms = yaw_ms;
  request.noise_mrad = 0.1;
  request.eog_display = plan_default_eog();
  const PlanResult plan = make_plan(request);
  REQUIRE(plan.point.rocket_uncertainty);
  const RocketUncertainty& u = *plan.point.rocket_uncertainty;
  CHECK(u.dominant.find("inertia") != std::string::npos);
  CHECK(u.rate_sigma_data_mrad_s == plan.point.mallaunch_sigma_mrad_s);
  CHECK(u.rate_sigma_combined_mrad_s == Approx(std::hypot(u.rate_sigma_data_mrad_s, u.rate_sigma_rocket_mrad_s)));

  FitSamples samples = plan_samples(request, std::nullopt, std::nullopt);
  const TwoBodyModel model(request.rocket);
  std::vector<double> p, y;
  model_curves(model, request.eog_display, samples.pitch.t_s, p, y);
  samples.pitch.value_mrad = p;
  model_curves(model, request.eog_display, samples.yaw.t_s, p, y);
  samples.yaw.value_mrad = y;
  const MonteCarlo mc = monte_carlo(request.rocket, samples, 0.1, 0.1, 1000, 17);
  INFO("Monte Carlo sigma(|omega'|) " << mc.rate_sigma << ", planned " << u.rate_sigma_rocket_mrad_s);
  CHECK(u.rate_sigma_rocket_mrad_s == Approx(mc.rate_sigma).epsilon(0.10));

  request.rocket = rocket_preset("gem8");
  CHECK_FALSE(make_plan(request).point.rocket_uncertainty);
}

TEST_CASE("lever-fit --json carries the three sigmas and the dominant factor", "[tolerance][cli]") {
  const std::string toml = std::string(LEVER_BINARY_DIR) + "/test-tolerance-gem8.toml";
  {
    std::ofstream out(toml);
    out << kGem8Toml << "[tolerance]\njoint_stiffness = 0.05\nbody2_transverse_inertia = 0.02\n";
  }
  const Report r = fit_flight_file(LEVER_SOURCE_DIR "/datasets/gem8/lever.csv", toml, {});
  const nlohmann::ordered_json j = to_json(r);
  REQUIRE(j.contains("rocket_uncertainty"));
  const auto& ru = j["rocket_uncertainty"];
  CHECK(ru["dominant"] == r.rocket_uncertainty->dominant);
  CHECK(ru["factors"].size() == 2);
  const double data = ru["rate_mrad_s"]["sigma_data"], rocket = ru["rate_mrad_s"]["sigma_rocket"],
               combined = ru["rate_mrad_s"]["sigma_combined"];
  CHECK(data == j["mallaunch"]["rate_mrad_s"]["sigma"].get<double>());
  CHECK(rocket > 0.0);
  CHECK(combined == Approx(std::sqrt(data * data + rocket * rocket)));
  CHECK(json_text(r, nullptr) == j.dump(2) + "\n");  // both writers agree on the new object
  std::filesystem::remove(toml);
}
