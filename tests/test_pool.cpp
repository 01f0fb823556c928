// lever-fit pool (docs/pool.md): simulated archives (the nonlinear simulation at random flight
// conditions, GEM 8's shipped instants and 0.1 mrad noise) with a known common rocket factor,
// pooled; the pooled factor must find it, its sigma shrink as 1/sqrt(N), the homogeneity test
// must name the flights of another rocket, and the written rocket must refit better.
#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "lever/errors.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/io/rocket_writer.hpp"
#include "lever/model/nonlinear_sim.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/rocket_factors.hpp"
#include "lever/model/two_body.hpp"
#include "lever/pool/pool.hpp"
#include "lever/pool/pool_report.hpp"
#include "lever/report/flight.hpp"
#include "lever/sim/simulate.hpp"
#include "support/run_command.hpp"

using namespace lever;

namespace {

struct SimArchive {
  std::vector<PoolInput> flights;
  std::vector<double> true_rate_mrad_s;  ///< |H_perp| / I_T of the simulation at EOG
  std::vector<bool> odd;
  std::vector<std::array<double, 2>> bias_mrad;  ///< the sensor bias added to pitch and yaw
};

/// A random EOG state (SI): nose angles up to 1 mrad, rates 50-500 mrad/s in any direction,
/// misalignment up to 5 mrad.
Params random_state(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), rate(0.05, 0.5), phase(0.0, 2.0 * 3.141592653589793);
  const double r = rate(rng), ph = phase(rng);
  Params p;
  p << 1e-3 * u(rng), 1e-3 * u(rng), r * std::cos(ph), r * std::sin(ph), 5e-3 * u(rng), 5e-3 * u(rng);
  return p;
}

/// N flights of `nominal` whose factor `factor_name` is `factor` (or `odd_factor` for a share
/// `odd_fraction` of them, every 1/odd_fraction-th flight), simulated by the nonlinear model at
/// the shipped record's instants (closed_form: the closed form, for the quick cases); with
/// bias_sigma_mrad > 0 every flight gets its own sensor bias in each channel, N(0, bias_sigma).
SimArchive simulate_archive(const Rocket& nominal, const std::string& factor_name, int n, double factor,
                            std::uint64_t seed, double odd_fraction = 0.0, double odd_factor = 1.0,
                            bool closed_form = false, double bias_sigma_mrad = 0.0) {
  const LeverRecord shipped = read_lever_csv(LEVER_SOURCE_DIR "/datasets/gem8/lever.csv");
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 0.1);
  const int index = rocket_factor_index(factor_name);
  const int every = odd_fraction > 0.0 ? static_cast<int>(std::lround(1.0 / odd_fraction)) : 0;
  SimArchive a;
  for (int i = 0; i < n; ++i) {
    const bool odd = every > 0 && i % every == every - 1;
    const Rocket truth = scale_rocket_factor(nominal, index, odd ? odd_factor : factor);
    const Params p = random_state(rng);
    std::array<double, 2> bias{0.0, 0.0};
    if (bias_sigma_mrad > 0.0) {
      std::normal_distribution<double> b(0.0, bias_sigma_mrad);
      bias = {b(rng), b(rng)};
    }
    LeverRecord rec;
    rec.source = "sim/flight-" + std::to_string(1000 + i) + ".csv";
    rec.flight = rec.source;
    for (const auto* ch : {&shipped.pitch, &shipped.yaw}) {
      std::vector<double> t_s;
      for (const double t : ch->time_ms) t_s.push_back(1e-3 * t);
      Channel& out = ch == &shipped.pitch ? rec.pitch : rec.yaw;
      out.time_ms = ch->time_ms;
      std::vector<double> pitch, yaw;
      if (closed_form) {
        model_curves(TwoBodyModel(truth), 1e3 * p, t_s, pitch, yaw);
      } else {
        for (const NonlinearSample& s : simulate_nonlinear(truth, p, t_s)) {
          pitch.push_back(1e3 * s.pitch_rad);
          yaw.push_back(1e3 * s.yaw_rad);
        }
      }
      const std::vector<double>& v = ch == &shipped.pitch ? pitch : yaw;
      for (std::size_t k = 0; k < v.size(); ++k) {
        out.value_mrad.push_back(v[k] + bias[ch == &shipped.pitch ? 0 : 1] + noise(rng));
        out.line.push_back(static_cast<int>(k) + 1);
      }
    }
    SimRequest req;
    req.rocket = truth;
    req.truth = p;
    req.model = SimModel::kNonlinear;
    a.true_rate_mrad_s.push_back(true_transverse_rate_mrad_s(req).norm());
    a.flights.push_back({rec.source, std::move(rec)});
    a.odd.push_back(odd);
    a.bias_mrad.push_back(bias);
  }
  return a;
}

PoolOptions share(const std::string& name) {
  PoolOptions o;
  o.share = {rocket_factor_index(name)};
  return o;
}

}  // namespace

TEST_CASE("pool finds a common stiffness factor of a small closed-form archive", "[pool]") {
  // Quick and sanitizer-friendly: 12 closed-form flights, 2% stiffer than the file says.
  const Rocket gem8 = rocket_preset("gem8");
  const SimArchive a = simulate_archive(gem8, "joint_stiffness", 12, 1.02, 7, 0.0, 1.0, true);
  const PoolResult r = pool_flights(a.flights, gem8, "gem8", share("joint_stiffness"));
  REQUIRE(r.shared.size() == 1);
  REQUIRE(r.failed.empty());
  INFO("pooled " << r.shared[0].value << " +- " << r.shared[0].sigma);
  CHECK(std::abs(r.shared[0].value - 1.02) < 3.0 * r.shared[0].sigma);
  CHECK(r.shared[0].sigma < 0.002);
  CHECK(r.homogeneity_p > 0.001);
  CHECK(r.odd_flights.empty());
  CHECK(r.linear_solver.find("SCHUR") != std::string::npos);
  // pool.json carries the keys.
  const auto j = pool_json(r);
  CHECK(j["shared"]["joint_stiffness"]["value"].get<double>() == r.shared[0].value);
  CHECK(j["homogeneity"].contains("p_value"));
  CHECK(j["homogeneity"]["flights"].is_array());

  // The written rocket reads back to the pooled values, with the sigma as its tolerance.
  const Rocket written = parse_rocket_toml(rocket_toml(r.pooled_rocket(), "test"), "pooled.toml");
  CHECK(written.stiffness_N_m_per_rad == Approx(1.491e6 * r.shared[0].value).epsilon(1e-15));
  CHECK(written.tolerance[static_cast<std::size_t>(rocket_factor_index("joint_stiffness"))] ==
        Approx(r.shared[0].sigma / r.shared[0].value).epsilon(1e-15));
  CHECK(written.damping_N_m_s_per_rad == gem8.damping_N_m_s_per_rad);
}

TEST_CASE("a tolerance enters as a prior: the informations add", "[pool]") {
  // The prior is one more quadratic term, (F - 1)^2 / s^2: the pooled information is the data's
  // plus 1/s^2, whatever the data (checked against the pool without the prior).
  Rocket gem8 = rocket_preset("gem8");
  const SimArchive a = simulate_archive(gem8, "joint_damping", 8, 1.0, 21, 0.0, 1.0, true);
  const PoolOptions o = share("joint_damping");
  const double free_sigma = pool_flights(a.flights, gem8, "gem8", o).shared[0].sigma;
  gem8.tolerance[static_cast<std::size_t>(rocket_factor_index("joint_damping"))] = 0.05;
  const PoolResult with = pool_flights(a.flights, gem8, "gem8", o);
  CHECK(with.shared[0].prior_sigma == 0.05);
  CHECK(1.0 / (with.shared[0].sigma * with.shared[0].sigma) ==
        Approx(1.0 / (free_sigma * free_sigma) + 1.0 / (0.05 * 0.05)).epsilon(0.01));
  PoolOptions no_prior = o;
  no_prior.priors = false;
  CHECK(pool_flights(a.flights, gem8, "gem8", no_prior).shared[0].sigma == Approx(free_sigma).epsilon(1e-9));
}

TEST_CASE("a robust loss per sample keeps outliers out of the pooled factor", "[pool]") {
  // 12 closed-form flights 2% stiffer; in each, three samples displaced by 3 mrad (30 sigma).
  const Rocket gem8 = rocket_preset("gem8");
  SimArchive a = simulate_archive(gem8, "joint_stiffness", 12, 1.02, 9, 0.0, 1.0, true);
  // The reference is the same archive without the outliers: what the loss should give back
  // (1.02 itself is a sigma or two away on 12 flights' noise).
  const double clean = pool_flights(a.flights, gem8, "gem8", share("joint_stiffness")).shared[0].value;
  for (PoolInput& f : a.flights) {
    for (const std::size_t k : {3u, 9u, 15u}) f.record.pitch.value_mrad[k] += 3.0;
  }
  const PoolResult plain = pool_flights(a.flights, gem8, "gem8", share("joint_stiffness"));
  PoolOptions robust = share("joint_stiffness");
  robust.fit.loss = parse_loss("huber:0.3");
  const PoolResult r = pool_flights(a.flights, gem8, "gem8", robust);
  INFO("without outliers " << clean << "; squared " << plain.shared[0].value << " +- " << plain.shared[0].sigma
                           << ", huber " << r.shared[0].value << " +- " << r.shared[0].sigma);
  CHECK(std::abs(r.shared[0].value - 1.02) < 3.0 * r.shared[0].sigma);
  CHECK(std::abs(r.shared[0].value - clean) < std::abs(plain.shared[0].value - clean));
  CHECK(r.shared[0].sigma < plain.shared[0].sigma);
  // The outliers sit at the same instants in every flight, so a bounded pull (Huber's) still adds
  // up over the archive; a redescending loss (Cauchy's) gives back more of the clean value.
  robust.fit.loss = parse_loss("cauchy:0.3");
  const PoolResult c = pool_flights(a.flights, gem8, "gem8", robust);
  INFO("cauchy " << c.shared[0].value << " +- " << c.shared[0].sigma);
  CHECK(std::abs(c.shared[0].value - clean) < std::abs(r.shared[0].value - clean));
}

TEST_CASE("a sensor bias of its own in every flight: --per-flight sensor_bias", "[pool]") {
  // 16 closed-form flights 2% stiffer than the file, each with its own pitch and yaw bias,
  // N(0, 0.5 mrad), against 0.1 mrad noise. Without the per-flight bias the six cannot take it
  // up; with it the pool finds the stiffness and every flight's bias.
  const Rocket gem8 = rocket_preset("gem8");
  const SimArchive a = simulate_archive(gem8, "joint_stiffness", 16, 1.02, 31, 0.0, 1.0, true, 0.5);
  const PoolResult plain = pool_flights(a.flights, gem8, "gem8", share("joint_stiffness"));
  PoolOptions o = share("joint_stiffness");
  o.per_flight = parse_per_flight({"sensor_bias"});
  const PoolResult r = pool_flights(a.flights, gem8, "gem8", o);
  const PoolShared& s0 = plain.shared[0];
  const PoolShared& s1 = r.shared[0];
  INFO("without: " << s0.value << " +- " << s0.sigma << ", homogeneity p " << plain.homogeneity_p << "; with: "
                   << s1.value << " +- " << s1.sigma << ", p " << r.homogeneity_p);
  // A bias does not pull the factor (its column is uncorrelated, over flights at random
  // conditions, with the stiffness's), but left out it is noise to the weights: the flights'
  // sigmas grow and with them the pooled one.
  double noise_without = 0.0, noise_with = 0.0;
  for (std::size_t i = 0; i < a.flights.size(); ++i) {
    noise_without += plain.flights[i].pitch_noise_mrad + plain.flights[i].yaw_noise_mrad;
    noise_with += r.flights[i].pitch_noise_mrad + r.flights[i].yaw_noise_mrad;
  }
  INFO("mean channel noise: without " << noise_without / 32.0 << " mrad, with " << noise_with / 32.0);
  CHECK(noise_without > 1.2 * noise_with);
  CHECK(s1.sigma < 0.85 * s0.sigma);
  CHECK(std::abs(s1.value - 1.02) < 3.0 * s1.sigma);
  CHECK(r.homogeneity_p > 0.001);
  REQUIRE(r.per_flight == std::vector<std::string>{"sensor_bias"});
  REQUIRE(r.per_flight_params == std::vector<std::string>{"bias_pitch_mrad", "bias_yaw_mrad"});
  double worst = 0.0;
  for (std::size_t i = 0; i < a.flights.size(); ++i) {
    REQUIRE(r.flights[i].effect.size() == 2);
    for (Eigen::Index c = 0; c < 2; ++c) {
      const double z = (r.flights[i].effect(c) - a.bias_mrad[i][static_cast<std::size_t>(c)]) / r.flights[i].effect_sigma(c);
      worst = std::max(worst, std::abs(z));
    }
  }
  INFO("largest bias error " << worst << " sigma; flight 0 pitch bias " << r.flights[0].effect(0) << " +- "
                             << r.flights[0].effect_sigma(0) << " (truth " << a.bias_mrad[0][0] << ")");
  CHECK(worst < 3.0);
  // pool.json names the per-flight effects; flights.csv carries each flight's values.
  CHECK(pool_json(r)["per_flight"] == nlohmann::ordered_json::array({"sensor_bias"}));
  CHECK(pool_json(plain)["per_flight"].empty());
  const std::string csv = pool_csv(r);
  CHECK(csv.find(",bias_pitch_mrad,bias_pitch_mrad_sigma,bias_yaw_mrad,bias_yaw_mrad_sigma,") != std::string::npos);
}

TEST_CASE("a per-flight launcher rate, whose columns depend on the rocket, is zero when there is none", "[pool]") {
  // launcher_rate's response goes through the joint: its columns are differenced in the
  // stiffness with the six (docs/pool.md §2). Flights without launcher motion: the pooled
  // stiffness as without the effect, every flight's launcher rate zero within 3 sigma.
  const Rocket gem8 = rocket_preset("gem8");
  const SimArchive a = simulate_archive(gem8, "joint_stiffness", 12, 1.02, 7, 0.0, 1.0, true);
  PoolOptions o = share("joint_stiffness");
  o.per_flight = {Effect::kLauncherRate};
  const PoolResult r = pool_flights(a.flights, gem8, "gem8", o);
  INFO("pooled " << r.shared[0].value << " +- " << r.shared[0].sigma);
  CHECK(std::abs(r.shared[0].value - 1.02) < 3.0 * r.shared[0].sigma);
  REQUIRE(r.per_flight_params == std::vector<std::string>{"launcher_rate_y_mrad_s", "launcher_rate_z_mrad_s"});
  int outside = 0;
  for (const PoolFlight& f : r.flights)
    for (Eigen::Index c = 0; c < 2; ++c) outside += std::abs(f.effect(c)) > 3.0 * f.effect_sigma(c);
  CHECK(outside <= 1);
}

TEST_CASE("per-flight effects: only the linear ones, each once", "[pool]") {
  CHECK(parse_per_flight({"sensor_bias", "launcher_rate"}) ==
        std::vector<Effect>{Effect::kSensorBias, Effect::kLauncherRate});
  CHECK_THROWS_WITH(parse_per_flight({"sensor_bais"}),
                    "'sensor_bais' is not a catalog effect (per-flight effects: sensor_bias, launcher_rate, "
                    "dynamic_imbalance)");
  CHECK_THROWS_WITH(parse_per_flight({"clock_scale"}), Catch::Contains("only effects linear in their parameters"));
  CHECK_THROWS_WITH(parse_per_flight({"sensor_bias", "sensor_bias"}), "'sensor_bias' is given twice");
  PoolOptions o = share("joint_stiffness");
  o.per_flight = {Effect::kSpinRateDrift};
  const Rocket gem8 = rocket_preset("gem8");
  const SimArchive a = simulate_archive(gem8, "joint_stiffness", 2, 1.0, 3, 0.0, 1.0, true);
  CHECK_THROWS_AS(pool_flights(a.flights, gem8, "gem8", o), ModelError);
  // A flight without yaw samples cannot have a yaw bias: it is left out with the reason.
  SimArchive b = simulate_archive(gem8, "joint_stiffness", 3, 1.0, 5, 0.0, 1.0, true);
  b.flights[1].record.yaw = Channel{};
  PoolOptions bias = share("joint_stiffness");
  bias.per_flight = {Effect::kSensorBias};
  const PoolResult r = pool_flights(b.flights, gem8, "gem8", bias);
  REQUIRE(r.failed.size() == 1);
  CHECK(r.failed[0].second.find("per-flight bias_yaw_mrad: not determined by this flight's samples") != std::string::npos);
  CHECK(r.flights.size() == 2);
}

TEST_CASE("pool refuses fewer flights than shared factors and repeated or unknown factors", "[pool]") {
  const Rocket gem8 = rocket_preset("gem8");
  const SimArchive a = simulate_archive(gem8, "joint_stiffness", 1, 1.0, 3, 0.0, 1.0, true);
  PoolOptions two;
  two.share = {rocket_factor_index("joint_stiffness"), rocket_factor_index("joint_damping")};
  CHECK_THROWS_AS(pool_flights(a.flights, gem8, "gem8", two), FitError);
  PoolOptions twice;
  twice.share = {rocket_factor_index("joint_stiffness"), rocket_factor_index("joint_stiffness")};
  CHECK_THROWS_AS(pool_flights(a.flights, gem8, "gem8", twice), ModelError);
  PoolOptions none;
  CHECK_THROWS_AS(pool_flights(a.flights, gem8, "gem8", none), ModelError);
}

TEST_CASE("lever-fit pool: outputs, skipped files and one-line errors", "[pool][cli]") {
  const auto dir = test::scratch_dir("pool-cli");
  const Rocket gem8 = rocket_preset("gem8");
  const SimArchive a = simulate_archive(gem8, "joint_stiffness", 6, 1.01, 11, 0.0, 1.0, true);
  std::filesystem::create_directories(dir / "archive");
  for (const PoolInput& f : a.flights) {
    LeverRecord rec = f.record;
    rec.rocket_ref = "gem8";
    std::ofstream out(dir / "archive" / std::filesystem::path(f.path).filename());
    write_lever_csv(out, rec);
  }
  {
    std::ofstream bad(dir / "archive" / "broken.csv");
    bad << "time_ms,pitch_mrad\n0,abc\n";
  }
  const std::string archive = (dir / "archive").string();
  const auto ok = test::run_tool("lever-fit", "pool " + archive + " --share joint_stiffness -o " + (dir / "out").string() +
                                                  " --write-rocket " + (dir / "pooled.toml").string());
  CHECK(ok.exit_code == 5);  // the broken file is reported and left out
  CHECK(ok.out.find("joint_stiffness") != std::string::npos);
  CHECK(ok.err.find("broken.csv") != std::string::npos);
  CHECK(std::filesystem::exists(dir / "out" / "pool.json"));
  CHECK(std::filesystem::exists(dir / "out" / "flights.csv"));
  const Rocket written = load_rocket_file(dir / "pooled.toml");
  CHECK(written.stiffness_N_m_per_rad > gem8.stiffness_N_m_per_rad);

  const auto unknown = test::run_tool("lever-fit", "pool " + archive + " --share joint_stifness -o " + (dir / "o2").string());
  CHECK(unknown.exit_code == 2);
  CHECK(unknown.err.find("'joint_stifness' is not a rocket factor") != std::string::npos);
  CHECK(std::count(unknown.err.begin(), unknown.err.end(), '\n') == 1);
  const auto mode = test::run_tool("lever-fit", "pool " + archive + " --share joint_stiffness --large-motion maybe -o " +
                                                    (dir / "o6").string());
  CHECK(mode.exit_code == 2);
  CHECK(mode.err.find("--large-motion: 'maybe' is not one of auto, on, off") != std::string::npos);
  CHECK(std::count(mode.err.begin(), mode.err.end(), '\n') == 1);
  CHECK(ok.out.find("large motion: the closed form's own error would move the shared factors by") != std::string::npos);

  // An output that cannot be written is the invocation's fault (status 2, the flag named), as
  // for every other command's files, never an internal error. (Root ignores permissions, so a
  // folder stands where the file must go, and a file's folder is missing.)
  std::filesystem::create_directories(dir / "o5" / "pool.json");
  const auto blocked = test::run_tool("lever-fit", "pool " + archive + " --share joint_stiffness -o " + (dir / "o5").string());
  CHECK(blocked.exit_code == 2);
  CHECK(blocked.err.find("-o: ") != std::string::npos);
  CHECK(blocked.err.find("pool.json") != std::string::npos);
  CHECK(blocked.err.find("internal error") == std::string::npos);
  CHECK(std::count(blocked.err.begin(), blocked.err.end(), '\n') == 1);
  const auto no_folder = test::run_tool("lever-fit", "pool " + archive + " --share joint_stiffness -o " +
                                                         (dir / "o7").string() + " --write-rocket " +
                                                         (dir / "missing" / "pooled.toml").string());
  CHECK(no_folder.exit_code == 2);
  CHECK(no_folder.err.find("--write-rocket: ") != std::string::npos);
  CHECK(std::count(no_folder.err.begin(), no_folder.err.end(), '\n') == 1);

  {
    LeverRecord rec = a.flights[0].record;
    rec.rocket_ref = "gem7";
    std::ofstream out(dir / "archive" / "other-rocket.csv");
    write_lever_csv(out, rec);
  }
  const auto two = test::run_tool("lever-fit", "pool " + archive + " --share joint_stiffness -o " + (dir / "o3").string());
  CHECK(two.exit_code == 2);
  CHECK(two.err.find("two different rockets") != std::string::npos);
  CHECK(std::count(two.err.begin(), two.err.end(), '\n') == 1);

  const auto few = test::run_tool("lever-fit", "pool " + (dir / "archive" / "flight-1000.csv").string() +
                                                   " --share joint_stiffness,joint_damping -o " + (dir / "o4").string());
  CHECK(few.exit_code == 4);
  CHECK(few.err.find("need at least as many flights as shared factors") != std::string::npos);
  CHECK(std::count(few.err.begin(), few.err.end(), '\n') == 1);
}

namespace {

/// The simulated flights as lever-csv files in `folder` (the rocket named in each).
void write_archive(const SimArchive& a, const std::filesystem::path& folder) {
  std::filesystem::create_directories(folder);
  for (const PoolInput& f : a.flights) {
    LeverRecord rec = f.record;
    rec.rocket_ref = "gem8";
    std::ofstream out(folder / std::filesystem::path(f.path).filename());
    write_lever_csv(out, rec);
  }
}

/// Non-overlapping occurrences of `what` in `text`.
std::size_t count_of(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

}  // namespace

TEST_CASE("lever-fit pool --per-flight and --plot: one-line errors, a marker per flight, the same pool.json",
          "[pool][cli][plot]") {
  const auto dir = test::scratch_dir("pool-plot");
  const Rocket gem8 = rocket_preset("gem8");
  // 8 closed-form flights, the last 5% stiffer: the homogeneity test names it.
  const SimArchive a = simulate_archive(gem8, "joint_stiffness", 8, 1.0, 13, 0.125, 1.05, true, 0.3);
  write_archive(a, dir / "archive");
  const std::string archive = (dir / "archive").string() + " --share joint_stiffness --per-flight sensor_bias";
  const auto plain = test::run_tool("lever-fit", "pool " + archive + " -o " + (dir / "o1").string());
  REQUIRE(plain.exit_code == 0);
  const auto svg = dir / "pool.svg";
  const auto plotted =
      test::run_tool("lever-fit", "pool " + archive + " -o " + (dir / "o2").string() + " --plot " + svg.string());
  INFO(plotted.err);
  REQUIRE(plotted.exit_code == 0);
  const std::string json = test::slurp(dir / "o1" / "pool.json");
  CHECK(json == test::slurp(dir / "o2" / "pool.json"));  // the figure is a view only
  CHECK(test::slurp(dir / "o1" / "flights.csv") == test::slurp(dir / "o2" / "flights.csv"));
  CHECK(json.find("\"per_flight\": [\n    \"sensor_bias\"\n  ]") != std::string::npos);
  const auto named = nlohmann::json::parse(json)["homogeneity"]["flights"];
  REQUIRE(named.size() == 1);
  CHECK(named[0].get<std::string>().find("flight-1007.csv") != std::string::npos);

  // The SVG: a whole document, one marker per flight. A marker is a "●" glyph placed once per
  // flight (plot_draw's samples): the glyph of the first marker in the flights' colour
  // (kData, rgb 60,60,60 = 23.529412%) is used once per flight, the named flight's in the
  // homogeneity colour (kLeftover, rgb 170,0,170).
  const std::string text = test::slurp(svg);
  REQUIRE(text.rfind("<?xml", 0) == 0);
  CHECK(count_of(text, "<svg") == 1);
  CHECK(text.find("</svg>") != std::string::npos);
  const std::string data_group = "<g style=\"fill:rgb(23.529412%,23.529412%,23.529412%);fill-opacity:1;\">";
  const std::size_t g = text.find(data_group);
  REQUIRE(g != std::string::npos);
  const std::size_t h = text.find("href=\"#glyph", g);
  REQUIRE(h != std::string::npos);
  const std::string glyph = text.substr(h, text.find('"', h + 6) + 1 - h);
  CHECK(count_of(text, glyph) == 8);
  std::size_t odd_markers = 0;
  const std::string odd_group = "<g style=\"fill:rgb(66.666667%,0%,66.666667%);fill-opacity:1;\">";
  for (std::size_t p = text.find(odd_group); p != std::string::npos; p = text.find(odd_group, p + 1))
    odd_markers += count_of(text.substr(p, text.find("</g>", p) - p), glyph);
  CHECK(odd_markers == 1);

  // Bad names and files: one line, exit 2, nothing fitted.
  const auto unknown = test::run_tool("lever-fit", "pool " + (dir / "archive").string() +
                                                       " --share joint_stiffness --per-flight sensor_bais -o " +
                                                       (dir / "o3").string());
  CHECK(unknown.exit_code == 2);
  CHECK(unknown.err.find("--per-flight: 'sensor_bais' is not a catalog effect (per-flight effects: sensor_bias, "
                         "launcher_rate, dynamic_imbalance)") != std::string::npos);
  CHECK(std::count(unknown.err.begin(), unknown.err.end(), '\n') == 1);
  const auto nonlinear = test::run_tool("lever-fit", "pool " + (dir / "archive").string() +
                                                         " --share joint_stiffness --per-flight clock_scale -o " +
                                                         (dir / "o4").string());
  CHECK(nonlinear.exit_code == 2);
  CHECK(nonlinear.err.find("'clock_scale' cannot be per-flight: only effects linear in their parameters") !=
        std::string::npos);
  CHECK(std::count(nonlinear.err.begin(), nonlinear.err.end(), '\n') == 1);
  const auto pdf = test::run_tool("lever-fit", "pool " + (dir / "archive").string() + " --share joint_stiffness -o " +
                                                   (dir / "o5").string() + " --plot " + (dir / "pool.pdf").string());
  CHECK(pdf.exit_code == 2);
  CHECK(pdf.err.find("unsupported format") != std::string::npos);
  CHECK_FALSE(std::filesystem::exists(dir / "o5" / "pool.json"));
}

TEST_CASE("pooled GEM 8 stiffness 1.003 at N = 25, 100, 400: within 3 sigma, sigma ~ 1/sqrt(N)", "[pool][slow]") {
  const Rocket gem8 = rocket_preset("gem8");
  std::vector<double> sigma;
  for (const int n : {25, 100, 400}) {
    const SimArchive a = simulate_archive(gem8, "joint_stiffness", n, 1.003, 100 + static_cast<std::uint64_t>(n));
    const PoolResult r = pool_flights(a.flights, gem8, "gem8", share("joint_stiffness"));
    const PoolShared& s = r.shared[0];
    INFO("N = " << n << ": " << s.value << " +- " << s.sigma << ", homogeneity p " << r.homogeneity_p);
    // GEM 8 at the shipped sampling: the closed form's own error is far below the sigma even at
    // 400 flights (estimated -0.006 sigma), so it is not corrected (docs/pool.md §5).
    CHECK_FALSE(r.large_motion.applied);
    CHECK(std::abs(r.large_motion.estimated_shift_sigma(0)) < 0.2);
    CHECK(std::abs(s.value - 1.003) < 3.0 * s.sigma);
    CHECK(r.homogeneity_p > 0.001);
    sigma.push_back(s.sigma);
  }
  CHECK(sigma[0] / sigma[1] == Approx(2.0).epsilon(0.20));
  CHECK(sigma[1] / sigma[2] == Approx(2.0).epsilon(0.20));
}

TEST_CASE("large motion: long fast GEM 7 records bias the closed form's pooled stiffness, and the correction removes it",
          "[pool]") {
  // 30 nonlinear GEM 7 records at 1 kHz over 500 ms, 300-500 mrad/s, the file's stiffness, no
  // noise (weighted as 0.02 mrad, the sigma that noise would give): the closed form's own error
  // (second order in the motion, of one sign from flight to flight) moves the pooled factor by
  // about a sigma, which no number of flights averages out. Without noise the move is all bias.
  const Rocket gem7 = rocket_preset("gem7");
  std::mt19937_64 rng(20261223);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<double> t_s, t_ms;
  for (int k = 0; k <= 500; ++k) {
    t_ms.push_back(k);
    t_s.push_back(1e-3 * k);
  }
  std::vector<PoolInput> flights;
  for (int i = 0; i < 30; ++i) {
    const double rate = 0.3 + 0.2 * u(rng), dir = 2.0 * 3.141592653589793 * u(rng);
    Params p = Params::Zero();
    p(kThetaRateN0) = rate * std::cos(dir);
    p(kPsiRateN0) = rate * std::sin(dir);
    p(kAlphaY) = 3e-3 * (2.0 * u(rng) - 1.0);
    p(kAlphaZ) = 3e-3 * (2.0 * u(rng) - 1.0);
    LeverRecord rec;
    rec.source = "fast/flight-" + std::to_string(i) + ".csv";
    rec.flight = rec.source;
    rec.pitch.time_ms = rec.yaw.time_ms = t_ms;
    int line = 0;
    for (const NonlinearSample& s : simulate_nonlinear(gem7, p, t_s)) {
      rec.pitch.value_mrad.push_back(1e3 * s.pitch_rad);
      rec.yaw.value_mrad.push_back(1e3 * s.yaw_rad);
      rec.pitch.line.push_back(++line);
      rec.yaw.line.push_back(line);
    }
    flights.push_back({rec.source, rec});
  }
  PoolOptions o = share("joint_stiffness");
  o.fit.pitch_noise_mrad = o.fit.yaw_noise_mrad = 0.02;
  o.large_motion = LargeMotionMode::kOff;
  const PoolResult off = pool_flights(flights, gem7, "gem7", o);
  o.large_motion = LargeMotionMode::kAuto;
  o.defect_jobs = 2;
  const PoolResult on = pool_flights(flights, gem7, "gem7", o);
  const PoolShared& a = off.shared[0];
  const PoolShared& b = on.shared[0];
  INFO("off " << a.value << " +- " << a.sigma << "; auto " << b.value << " +- " << b.sigma << ", estimated shift "
              << on.large_motion.estimated_shift_sigma(0) << " sigma, made " << on.large_motion.shift_sigma(0));
  CHECK(on.large_motion.applied);
  CHECK(on.large_motion.flights_checked == 30);
  CHECK(std::abs(a.value - 1.0) > 0.5 * a.sigma);  // without it, the bias is there: the test can fail
  CHECK(std::abs(b.value - 1.0) < 0.1 * std::abs(a.value - 1.0));  // the bias removed, not only moved
  CHECK(std::abs(b.value - 1.0) < 0.1 * b.sigma);
  // The estimate of the move, from the defects alone, is the move the correction made.
  CHECK(on.large_motion.estimated_shift_sigma(0) == Approx(on.large_motion.shift_sigma(0)).epsilon(0.10));
  CHECK(on.homogeneity_chi2 < 0.1 * off.homogeneity_chi2);  // the flights' own estimates agree once corrected
  // Threads of the simulations do not change a bit.
  o.defect_jobs = 1;
  CHECK(pool_flights(flights, gem7, "gem7", o).shared[0].value == b.value);
}

TEST_CASE("pooled GEM 7 damping 1.003 at N = 25, 100, 400: within 3 sigma, sigma ~ 1/sqrt(N)", "[pool][slow]") {
  const Rocket gem7 = rocket_preset("gem7");
  std::vector<double> sigma;
  for (const int n : {25, 100, 400}) {
    const SimArchive a = simulate_archive(gem7, "joint_damping", n, 1.003, 700 + static_cast<std::uint64_t>(n));
    const PoolResult r = pool_flights(a.flights, gem7, "gem7", share("joint_damping"));
    const PoolShared& s = r.shared[0];
    INFO("N = " << n << ": " << s.value << " +- " << s.sigma);
    CHECK(std::abs(s.value - 1.003) < 3.0 * s.sigma);
    sigma.push_back(s.sigma);
  }
  CHECK(sigma[0] / sigma[1] == Approx(2.0).epsilon(0.20));
  CHECK(sigma[1] / sigma[2] == Approx(2.0).epsilon(0.20));
}

TEST_CASE("10% of the flights 5% stiffer: homogeneity rejects and names them", "[pool][slow]") {
  const Rocket gem8 = rocket_preset("gem8");
  const SimArchive a = simulate_archive(gem8, "joint_stiffness", 100, 1.00, 55, 0.10, 1.05);
  const PoolResult r = pool_flights(a.flights, gem8, "gem8", share("joint_stiffness"));
  INFO("chi2 " << r.homogeneity_chi2 << " on " << r.homogeneity_dof << ", p " << r.homogeneity_p << ", named "
               << r.odd_flights.size());
  CHECK(r.homogeneity_p < 0.01);
  int odd = 0, named = 0, wrongly = 0;
  for (std::size_t i = 0; i < a.flights.size(); ++i) {
    odd += a.odd[i];
    named += a.odd[i] && r.flights[i].odd;
    wrongly += !a.odd[i] && r.flights[i].odd;
  }
  REQUIRE(odd == 10);
  CHECK(named >= 8);
  CHECK(wrongly <= 2);
}

namespace {

/// Each flight of an archive refitted with the nominal rocket and with the pool's written one:
/// the RMS and mean of |omega'| minus the simulation's H_perp / I_T under each.
struct RefitErrors {
  double rms_nominal = 0.0, rms_written = 0.0, mean_nominal = 0.0, mean_written = 0.0;
};

RefitErrors refit_errors(const SimArchive& a, const Rocket& nominal) {
  const PoolResult r = pool_flights(a.flights, nominal, "nominal", share("joint_stiffness"));
  const Rocket written = parse_rocket_toml(rocket_toml(r.pooled_rocket()), "pooled.toml");
  RefitErrors e;
  for (std::size_t i = 0; i < a.flights.size(); ++i) {
    const double truth = a.true_rate_mrad_s[i];
    const double e0 = fit_flight(a.flights[i].record, nominal, "nominal", {}).mallaunch().magnitude_mrad_s - truth;
    const double e1 = fit_flight(a.flights[i].record, written, "pooled.toml", {}).mallaunch().magnitude_mrad_s - truth;
    e.rms_nominal += e0 * e0;
    e.rms_written += e1 * e1;
    e.mean_nominal += e0;
    e.mean_written += e1;
  }
  const double n = static_cast<double>(a.flights.size());
  e.rms_nominal = std::sqrt(e.rms_nominal / n);
  e.rms_written = std::sqrt(e.rms_written / n);
  e.mean_nominal /= n;
  e.mean_written /= n;
  return e;
}

}  // namespace

TEST_CASE("at 1.003 and 400 flights too, the written rocket's refits are closer to the truth", "[pool][slow]") {
  // The archive: a 0.3% stiffness error moves |omega'| by a few tenths of a mrad/s a
  // flight against 2.8 of noise. The noise is the same in both refits of a flight, so the
  // squared-RMS difference is the bias removed (mean d^2) plus 2 mean(noise x d), whose spread
  // over 400 flights is ~0.1 mrad^2/s^2 against 0.82 here; another archive might show less.
  const RefitErrors e = refit_errors(simulate_archive(rocket_preset("gem8"), "joint_stiffness", 400, 1.003, 500),
                                     rocket_preset("gem8"));
  WARN("N = 400, stiffness 1.003: RMS rate error nominal " << e.rms_nominal << ", written rocket " << e.rms_written
                                                           << "; mean error " << e.mean_nominal << " -> " << e.mean_written);
  CHECK(e.rms_written < e.rms_nominal);
}

TEST_CASE("refitting with the written rocket gives smaller mallaunch-rate errors than the nominal one", "[pool][slow]") {
  // A 2% common stiffness error: large enough that its bias in |omega'| stands out of the
  // per-flight noise in an RMS over 100 flights.
  const RefitErrors e = refit_errors(simulate_archive(rocket_preset("gem8"), "joint_stiffness", 100, 1.02, 77),
                                     rocket_preset("gem8"));
  INFO("RMS rate error: nominal " << e.rms_nominal << ", written rocket " << e.rms_written);
  CHECK(e.rms_written < e.rms_nominal);
}

TEST_CASE("by hand: the pooled stiffness of closed-form and nonlinear archives at 1.003", "[.pool-bias]") {
  // Whether the 400-flight deviation is the estimator's own (the same on closed-form data, where
  // there is no model error) or the model's (docs/pool.md §5).
  const Rocket gem8 = rocket_preset("gem8");
  for (const double truth : {1.0, 1.003, 1.01})
    for (const std::uint64_t seed : {500ULL, 501ULL, 502ULL}) {
      const SimArchive a = simulate_archive(gem8, "joint_stiffness", 400, truth, seed, 0.0, 1.0, true);
      PoolOptions o = share("joint_stiffness");
      const PoolResult r = pool_flights(a.flights, gem8, "gem8", o);
      o.fit.pitch_noise_mrad = o.fit.yaw_noise_mrad = 0.1;  // the true noise as the weights
      const PoolResult w = pool_flights(a.flights, gem8, "gem8", o);
      WARN("closed form " << truth << " seed " << seed << ": " << r.shared[0].value << " +- " << r.shared[0].sigma
                          << " z = " << (r.shared[0].value - truth) / r.shared[0].sigma << "; true weights z = "
                          << (w.shared[0].value - truth) / w.shared[0].sigma);
    }
}

TEST_CASE("by hand: the homogeneity chi2 of homogeneous archives", "[.pool-chi2]") {
  const Rocket gem8 = rocket_preset("gem8");
  for (const std::uint64_t seed : {200ULL, 201ULL, 202ULL, 203ULL, 204ULL, 205ULL, 206ULL, 207ULL}) {
    const SimArchive a = simulate_archive(gem8, "joint_stiffness", 100, 1.003, seed);
    const PoolResult r = pool_flights(a.flights, gem8, "gem8", share("joint_stiffness"));
    WARN("seed " << seed << ": chi2/dof " << r.homogeneity_chi2 / r.homogeneity_dof << " p " << r.homogeneity_p
                 << " z " << (r.shared[0].value - 1.003) / r.shared[0].sigma);
  }
}
