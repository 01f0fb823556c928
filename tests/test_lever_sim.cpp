// Command-line tests of lever-sim: refusals, and the flight it writes.
#include <catch2/catch.hpp>

#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "lever/io/lever_csv.hpp"
#include "lever/model/effects.hpp"
#include "support/run_command.hpp"

using lever::test::run_tool;

namespace {
const char* kPaperFlags =
    "--rocket gem8 --pitch0-mrad 0.8722 --yaw0-mrad 0.1947 --pitch-rate0-mrad-s -387 "
    "--yaw-rate0-mrad-s 128.5 --alpha-y-mrad 0.685 --alpha-z-mrad 3.214";

bool one_line(const std::string& s) { return !s.empty() && s.find('\n') == s.size() - 1; }
}  // namespace

TEST_CASE("lever-sim refuses bad flags (status 2) and bad rocket files (status 3, as lever-fit) with one line", "[lever_sim][cli]") {
  const auto dir = lever::test::scratch_dir("lever-sim-bad");
  {
    std::ofstream f(dir / "negative.toml");
    f << lever::test::slurp(std::string(LEVER_SOURCE_DIR) + "/datasets/gem8.toml");
  }
  std::string text = lever::test::slurp(dir / "negative.toml");
  text.replace(text.find("mass_kg = 50.51"), 15, "mass_kg = -50.5");
  std::ofstream(dir / "negative.toml") << text;
  std::ofstream(dir / "garbage.toml") << "name = \"x\"\n[body1\nmass_kg = 1\n";

  // The one error map (lever/error_status.hpp): a rocket that is not a preset or a valid file is
  // a bad input file (3), as for lever-fit; bad flags and requests are 2.
  const std::vector<std::pair<std::string, int>> cases = {
      {"--rocket nosuchrocket", 3},
      {"--rocket " + (dir / "negative.toml").string(), 3},
      {"--rocket " + (dir / "garbage.toml").string(), 3},
      {"", 2},
      {"--rocket gem8 --dt-ms 0", 2},
      {"--rocket gem8 --dt-ms -1", 2},
      {"--rocket gem8 --t-end-ms -5", 2},
      {"--rocket gem8 --noise-mrad -0.1", 2},
      {"--rocket gem8 --pitch0-mrad abc", 2},
      {"--rocket gem8 --model modalish", 2},
      {"--rocket gem8 --unknown-flag 1", 2}};
  for (const auto& [args, status] : cases) {
    const auto r = run_tool("lever-sim", args);
    INFO("args: " << args << "\nstderr: " << r.err);
    CHECK(r.exit_code == status);
    CHECK(one_line(r.err));
    CHECK(r.err.rfind("lever-sim: ", 0) == 0);
    CHECK(r.out.empty());
  }
  const auto neg = run_tool("lever-sim", "--rocket " + (dir / "negative.toml").string());
  CHECK(neg.err.find("body1.mass_kg") != std::string::npos);
}

TEST_CASE("lever-sim closed-form and nonlinear flights agree and parse as lever-csv", "[lever_sim][cli]") {
  const auto closed = run_tool("lever-sim", std::string(kPaperFlags) + " --model closed-form --dt-ms 2");
  const auto nonlinear = run_tool("lever-sim", std::string(kPaperFlags) + " --model nonlinear --dt-ms 2");
  REQUIRE(closed.exit_code == 0);
  REQUIRE(nonlinear.exit_code == 0);
  const auto a = lever::parse_lever_csv(closed.out, "closed");
  const auto b = lever::parse_lever_csv(nonlinear.out, "nonlinear");
  REQUIRE(a.pitch.time_ms.size() == 126);  // 0, 2, ..., 250 ms
  REQUIRE(b.yaw.time_ms.size() == 126);
  CHECK(a.rocket_ref == "gem8");
  CHECK(a.pitch.value_mrad[0] == Approx(0.8722).margin(1e-6));  // Theta_n0 at EOG
  CHECK(a.yaw.value_mrad[0] == Approx(0.1947).margin(1e-6));
  double max_diff = 0.0;
  for (std::size_t i = 0; i < a.pitch.time_ms.size(); ++i)
    max_diff = std::max({max_diff, std::abs(a.pitch.value_mrad[i] - b.pitch.value_mrad[i]),
                         std::abs(a.yaw.value_mrad[i] - b.yaw.value_mrad[i])});
  CHECK(max_diff < 0.005);  // mrad: the linear-vs-nonlinear bound of issue 2
}

TEST_CASE("lever-sim noise has the requested standard deviation and follows the seed", "[lever_sim][cli]") {
  const std::string base = std::string(kPaperFlags) + " --t-end-ms 2000 --dt-ms 0.5";
  const auto clean = lever::parse_lever_csv(run_tool("lever-sim", base).out, "clean");
  const auto noisy = lever::parse_lever_csv(run_tool("lever-sim", base + " --noise-mrad 0.1 --seed 5").out, "n");
  const auto again = lever::parse_lever_csv(run_tool("lever-sim", base + " --noise-mrad 0.1 --seed 5").out, "n");
  const auto other = lever::parse_lever_csv(run_tool("lever-sim", base + " --noise-mrad 0.1 --seed 6").out, "n");
  double sum2 = 0.0, sum = 0.0;
  const std::size_t n = clean.pitch.value_mrad.size();
  for (std::size_t i = 0; i < n; ++i) {
    const double e = noisy.pitch.value_mrad[i] - clean.pitch.value_mrad[i];
    sum += e;
    sum2 += e * e;
  }
  // 4001 samples: the sample std is within 5% of 0.1 mrad with overwhelming probability.
  CHECK(std::sqrt(sum2 / n) == Approx(0.1).epsilon(0.05));
  CHECK(std::abs(sum / n) < 0.01);
  CHECK(noisy.pitch.value_mrad == again.pitch.value_mrad);
  CHECK(noisy.pitch.value_mrad != other.pitch.value_mrad);
}

TEST_CASE("lever-sim hides the lever's own defects: clock, gains, skew, outliers", "[lever_sim][cli]") {
  const std::string base = std::string(kPaperFlags) + " --model closed-form --dt-ms 1";
  const auto plain = lever::parse_lever_csv(run_tool("lever-sim", base).out, "plain");
  REQUIRE(plain.pitch.value_mrad.size() == 251);
  // True time = (1 + e) x file time: the sample written at 100 ms is the truth at 101 ms.
  const auto clock = lever::parse_lever_csv(run_tool("lever-sim", base + " --clock-scale 0.01").out, "clock");
  CHECK(clock.pitch.time_ms[100] == Approx(100.0));
  CHECK(clock.pitch.value_mrad[100] == Approx(plain.pitch.value_mrad[101]).margin(2e-4));
  CHECK(clock.yaw.value_mrad[200] == Approx(plain.yaw.value_mrad[202]).margin(2e-4));
  const auto gain = lever::parse_lever_csv(run_tool("lever-sim", base + " --channel-gain 2,0.5").out, "gain");
  for (std::size_t i : {0u, 57u, 250u}) {
    CHECK(gain.pitch.value_mrad[i] == Approx(2.0 * plain.pitch.value_mrad[i]).margin(2e-4));
    CHECK(gain.yaw.value_mrad[i] == Approx(0.5 * plain.yaw.value_mrad[i]).margin(2e-4));
  }
  // Axes 90 deg - 0.2 rad apart: each channel reads sin(0.1) of the other angle.
  const auto skew = lever::parse_lever_csv(run_tool("lever-sim", base + " --axis-skew-mrad 200").out, "skew");
  const double c = std::cos(0.1), s = std::sin(0.1);
  CHECK(skew.pitch.value_mrad[80] == Approx(c * plain.pitch.value_mrad[80] + s * plain.yaw.value_mrad[80]).margin(2e-4));
  CHECK(skew.yaw.value_mrad[80] == Approx(s * plain.pitch.value_mrad[80] + c * plain.yaw.value_mrad[80]).margin(2e-4));
  const auto bad = lever::parse_lever_csv(run_tool("lever-sim", base + " --outliers 4,5").out, "outliers");
  int moved = 0;
  for (std::size_t i = 0; i < plain.pitch.value_mrad.size(); ++i)
    for (const auto* ch : {&bad.pitch, &bad.yaw}) {
      const double d = ch->value_mrad[i] - (ch == &bad.pitch ? plain.pitch.value_mrad[i] : plain.yaw.value_mrad[i]);
      if (std::abs(d) > 1e-3) {
        ++moved;
        CHECK(std::abs(d) == Approx(5.0).margin(1e-3));
      }
    }
  CHECK(moved == 4);
  for (const char* args : {" --channel-gain 0,1", " --clock-scale 0.7", " --outliers -1,2", " --outliers 1.5,2"}) {
    const auto r = run_tool("lever-sim", base + args);
    INFO(args << ": " << r.err);
    CHECK(r.exit_code == 2);
    CHECK(one_line(r.err));
  }
}

TEST_CASE("every catalog effect has the lever-sim flag its entry names", "[lever_sim][cli][catalog]") {
  const auto help = run_tool("lever-sim", "--help");
  REQUIRE(help.exit_code == 0);
  for (const lever::EffectInfo& e : lever::effect_catalog()) {
    INFO(e.name << ": " << e.sim_flag);
    CHECK(help.out.find(e.sim_flag + " ") != std::string::npos);
  }
}

TEST_CASE("lever-sim --channel-delay-ms: each yaw sample is taken the delay before its tag", "[lever_sim][cli]") {
  // A delay of one sample interval: the yaw sample tagged t is the undelayed record's at t - dt,
  // and the first tag (before the true EOG for yaw) is not written; pitch is untouched.
  const auto plain = run_tool("lever-sim", std::string(kPaperFlags) + " --dt-ms 1");
  const auto late = run_tool("lever-sim", std::string(kPaperFlags) + " --dt-ms 1 --channel-delay-ms 1");
  REQUIRE(plain.exit_code == 0);
  REQUIRE(late.exit_code == 0);
  const auto a = lever::parse_lever_csv(plain.out, "plain");
  const auto b = lever::parse_lever_csv(late.out, "late");
  REQUIRE(b.yaw.time_ms.size() + 1 == a.yaw.time_ms.size());
  CHECK(b.pitch.value_mrad == a.pitch.value_mrad);
  for (std::size_t i = 0; i < b.yaw.time_ms.size(); ++i) {
    CHECK(b.yaw.time_ms[i] == a.yaw.time_ms[i + 1]);
    CHECK(b.yaw.value_mrad[i] == Approx(a.yaw.value_mrad[i]).margin(1e-9));
  }
  const auto bad = run_tool("lever-sim", "--rocket gem8 --channel-delay-ms nan");
  CHECK(bad.exit_code == 2);
}
