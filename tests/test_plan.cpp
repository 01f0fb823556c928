// `lever-fit plan` (app/cli_plan.hpp, docs/plan.md). The predicted uncertainties are checked
// against the fit's own reported uncertainties and against the spread of estimates from
// simulated records; bad plans must be refused with one line and exit status 2.
#include <catch2/catch.hpp>

#include <unistd.h>

#include <algorithm>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "lever/app/cli_fit.hpp"
#include "lever/app/cli_plan.hpp"
#include "lever/estimation/plan.hpp"
#include "lever/report/plan_report.hpp"
#include "lever/errors.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "support/paper_values.hpp"

using namespace lever;

namespace {

const std::string kShipped = std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv";

PlanRequest gem8_request() {
  PlanRequest r;
  r.rocket = rocket_preset("gem8");
  r.rocket_name = "gem8";
  r.eog_display = to_display(test::paper_gem8_lsq());
  return r;
}

PlanRequest shipped_request() {
  PlanRequest r = gem8_request();
  std::vector<double> tp, ty;
  plan_instants(read_lever_csv(kShipped), tp, ty);
  r.pitch_times_ms = tp;
  r.yaw_times_ms = ty;
  r.times_source = kShipped;
  return r;
}

struct Run {
  int status;
  std::string out, err;
};

Run run_plan(std::vector<std::string> args) {
  args.insert(args.begin(), "plan");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  std::ostringstream out, err;
  const int status = run_plan_command(static_cast<int>(argv.size()), argv.data(), out, err);
  return {status, out.str(), err.str()};
}

}  // namespace

TEST_CASE("plan's sigmas are the fit's reported sigmas on the same instants with the noise given", "[plan]") {
  const LeverRecord rec = read_lever_csv(kShipped);
  const FitSamples samples = select_samples(rec);
  const TwoBodyModel model(rocket_preset("gem8"));
  FitOptions opt;
  opt.pitch_noise_mrad = opt.yaw_noise_mrad = 0.1;
  const FitResult f = fit(model, samples, opt);
  PlanRequest r = shipped_request();
  r.noise_mrad = 0.1;
  r.eog_display = f.value;  // the mallaunch sigma depends on the direction of the rates
  const PlanResult plan = make_plan(r);
  for (int j = 0; j < kNumParams; ++j) CHECK(plan.point.sigma(j) == Approx(f.sigma_white(j)).epsilon(1e-6));
  const Mallaunch m = mallaunch(model, f.value, f.cov_white);
  CHECK(plan.point.mallaunch_sigma_mrad_s == Approx(m.sigma_mrad_s).epsilon(1e-6));
  CHECK(plan.point.pitch_samples == 22);
  CHECK(plan.point.yaw_samples == 25);
}

TEST_CASE("the spread of 500 simulated records' estimates is the predicted sigma", "[plan][slow]") {
  // Closed-form truth at the paper's GEM 8 state, independent Gaussian noise, the real fit.
  const Rocket rocket = rocket_preset("gem8");
  const TwoBodyModel model(rocket);
  const Params truth = test::paper_gem8_lsq();
  for (const bool shipped : {true, false}) {
    PlanRequest r = shipped ? shipped_request() : gem8_request();
    if (!shipped) {
      r.rate_hz = 400.0;
      r.t_end_ms = 150.0;
    }
    r.noise_mrad = 0.1;
    const PlanResult plan = make_plan(r);
    const FitSamples grid = plan_samples(r, r.rate_hz, r.t_end_ms);
    std::vector<double> tp_mrad, ty_mrad;
    for (double t : grid.pitch.t_s) tp_mrad.push_back(model.nose_angles(truth, t).pitch_rad * 1e3);
    for (double t : grid.yaw.t_s) ty_mrad.push_back(model.nose_angles(truth, t).yaw_rad * 1e3);
    std::mt19937_64 rng(shipped ? 31 : 32);
    std::normal_distribution<double> gauss(0.0, r.noise_mrad);
    const int records = 500;
    std::vector<Params> est;
    std::vector<double> rate;
    FitOptions opt;
    opt.pitch_noise_mrad = opt.yaw_noise_mrad = r.noise_mrad;
    const double c = model.precession_share();
    for (int k = 0; k < records; ++k) {
      std::vector<double> p = tp_mrad, y = ty_mrad;
      for (double& v : p) v += gauss(rng);
      for (double& v : y) v += gauss(rng);
      const FitResult f = fit(model, make_samples(grid.pitch.time_ms, p, grid.yaw.time_ms, y), opt);
      est.push_back(f.value);
      rate.push_back(c * std::hypot(f.value(kThetaRateN0), f.value(kPsiRateN0)));
    }
    auto sd = [&](auto get) {
      double m = 0, s = 0;
      for (int k = 0; k < records; ++k) m += get(k) / records;
      for (int k = 0; k < records; ++k) s += (get(k) - m) * (get(k) - m) / (records - 1);
      return std::sqrt(s);
    };
    INFO((shipped ? "shipped sampling" : "400 Hz over 150 ms"));
    for (int j = 0; j < kNumParams; ++j) {
      INFO(param_names()[static_cast<std::size_t>(j)]);
      // 500 records: the sample sd has a 3.2% relative error, so 10% is three of them.
      CHECK(sd([&](int k) { return est[static_cast<std::size_t>(k)](j); }) ==
            Approx(plan.point.sigma(j)).epsilon(0.10));
    }
    CHECK(sd([&](int k) { return rate[static_cast<std::size_t>(k)]; }) ==
          Approx(plan.point.mallaunch_sigma_mrad_s).epsilon(0.10));
  }
}

TEST_CASE("denser and longer samplings predict smaller sigmas, sweeps are log-spaced", "[plan]") {
  PlanRequest r = gem8_request();
  r.t_end_ms = 200.0;
  r.sweeps = {{PlanSweep::Quantity::kRate, 100.0, 1600.0, 5}, {PlanSweep::Quantity::kTEnd, 50.0, 400.0, 4}};
  r.sweep_effect = Effect::kSensorBias;
  const PlanResult plan = make_plan(r);
  REQUIRE(plan.sweep.size() == 9);
  for (std::size_t i = 1; i < 5; ++i) {
    CHECK(plan.sweep[i].value / plan.sweep[i - 1].value == Approx(2.0).epsilon(1e-12));
    CHECK(plan.sweep[i].mallaunch_sigma_mrad_s < plan.sweep[i - 1].mallaunch_sigma_mrad_s);
    CHECK(plan.sweep[i].detection_limit < plan.sweep[i - 1].detection_limit);
  }
  // White noise, same record length: sigma falls as 1/sqrt(samples) (16x rate: 1/4) up to the
  // discreteness of the instants.
  CHECK(plan.sweep[4].mallaunch_sigma_mrad_s / plan.sweep[0].mallaunch_sigma_mrad_s ==
        Approx(std::sqrt(double(plan.sweep[0].samples) / plan.sweep[4].samples)).epsilon(0.05));
  for (std::size_t i = 6; i < 9; ++i) CHECK(plan.sweep[i].mallaunch_sigma_mrad_s < plan.sweep[i - 1].mallaunch_sigma_mrad_s);
}

TEST_CASE("the target answer is the cheapest swept setting that reaches it", "[plan]") {
  PlanRequest r = gem8_request();
  r.t_end_ms = 250.0;
  r.sweeps = {{PlanSweep::Quantity::kRate, 50.0, 5000.0, 8}};
  r.target_sigma_mrad_s = 1.0;
  const PlanResult plan = make_plan(r);
  REQUIRE(plan.target.size() == 1);
  REQUIRE(plan.target[0].value);
  const double best = *plan.target[0].value;
  CHECK(plan.target[0].mallaunch_sigma_mrad_s <= 1.0);
  PlanRequest cheaper = r;
  cheaper.sweeps.clear();
  cheaper.target_sigma_mrad_s.reset();
  cheaper.rate_hz = best * 0.99;
  CHECK(make_plan(cheaper).point.mallaunch_sigma_mrad_s > 1.0);
  r.target_sigma_mrad_s = 1e-3;  // out of reach of the range
  CHECK_FALSE(make_plan(r).target.at(0).value);
}

TEST_CASE("plan JSON has the issue's keys and every catalog effect's limit, the same bytes every run", "[plan]") {
  const Run a = run_plan({"--times-ms", kShipped, "--json"});
  REQUIRE(a.status == 0);
  CHECK(a.err.empty());
  const auto j = nlohmann::json::parse(a.out);
  CHECK(j["schema"] == "lever-fit-plan/1");
  for (const char* key : {"theta_n0_mrad", "psi_n0_mrad", "theta_rate_n0_mrad_s", "psi_rate_n0_mrad_s", "alpha_y_mrad",
                          "alpha_z_mrad", "mallaunch_rate_mrad_s"})
    CHECK(j["sigma"][key].is_number());
  CHECK(j["sigma"].size() == 7);
  REQUIRE(j["correlation"].size() == 6);
  for (int i = 0; i < 6; ++i) CHECK(j["correlation"][i][i].get<double>() == Approx(1.0));
  for (const EffectInfo& e : effect_catalog()) {
    INFO(e.name);
    CHECK(j["detection_limits"].contains(e.name));
    if (!e.params.empty()) CHECK(j["detection_limits"][e.name]["value"].is_number());
  }
  CHECK(run_plan({"--times-ms", kShipped, "--json"}).out == a.out);
}

TEST_CASE("plan writes the sweep figure", "[plan]") {
  const auto dir = std::filesystem::temp_directory_path() / fmt::format("lever-plan-{}", ::getpid());
  std::filesystem::create_directories(dir);
  const std::string png = (dir / "sweep.png").string();
  const Run r = run_plan({"--sweep", "rate=100:2000:4", "--sweep", "t_end=100:400:3", "--target-sigma-mrad-s", "2",
                          "--plot", png});
  REQUIRE(r.status == 0);
  std::ifstream f(png, std::ios::binary);
  char magic[4] = {};
  f.read(magic, 4);
  CHECK(std::string(magic + 1, 3) == "PNG");
  CHECK(r.out.find("lowest rate_hz reaching it") != std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST_CASE("bad plans are refused with one line and status 2", "[plan]") {
  const std::vector<std::vector<std::string>> bad = {
      {"--rate-hz", "10", "--t-end-ms", "100"},  // 2 + 2 samples for six parameters
      {"--t-end-ms", "0"},
      {"--t-end-ms", "-5"},
      {"--noise-mrad", "-0.1"},
      {"--noise-mrad", "0"},
      {"--sweep", "rate=500:100"},
      {"--sweep", "t_end=100:100"},
      {"--sweep", "speed=1:2"},
      {"--rate-hz", "0"},
      {"--pitch-only", "--yaw-only"},
      {"--eog", "1,2,3"},
      {"--rate-hz", "500", "--times-ms", kShipped},
  };
  for (const auto& args : bad) {
    const Run r = run_plan(args);
    INFO(r.err);
    CHECK(r.status == kExitUsage);
    CHECK(r.out.empty());
    CHECK(r.err.rfind("lever-fit: ", 0) == 0);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  }
  const Run missing = run_plan({"--times-ms", "/nonexistent/lever.csv"});
  CHECK(missing.status == kExitInput);
  CHECK(std::count(missing.err.begin(), missing.err.end(), '\n') == 1);
}

TEST_CASE("one channel alone still determines the six parameters, less well", "[plan]") {
  PlanRequest both = gem8_request(), pitch = gem8_request();
  pitch.yaw = false;
  const PlanPoint a = make_plan(both).point, b = make_plan(pitch).point;
  CHECK(b.yaw_samples == 0);
  for (int j = 0; j < kNumParams; ++j) CHECK(b.sigma(j) > a.sigma(j));
}
