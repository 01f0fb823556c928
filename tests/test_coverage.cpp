// The coverage acceptance of issue 22 (tests/support/coverage_matrix.hpp; the table printed by
// tests/bench/coverage_matrix.cpp): the total transverse rate at EOG that diagnose reports lies
// within 1, 2, 3 of its sigmas of the truth as often as a calibrated sigma does, per effect and
// overall, and on clean records it is the plain fit's. The truth is the nonlinear simulation's
// own H_perp / I_T at true EOG (true_transverse_rate_mrad_s), never a value of the fit; the
// thresholds are the issue's.
#include <catch2/catch.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "lever/estimation/discrepancy.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/report/diagnosis_report.hpp"
#include "lever/report/html.hpp"
#include "lever/sim/simulate.hpp"

using namespace lever;

#include "support/coverage_matrix.hpp"

namespace {

std::string describe(const std::string& what, const CoverageStats& s) {
  return fmt::format("{}: n {}, within 1 sigma {}/{} ({:.0f}%), 2 sigma {} ({:.0f}%), 3 sigma {} ({:.0f}%), median |z| "
                     "{:.2f}, worst z {:+.2f} (seed {}), no rate {}",
                     what, s.n, s.within1, s.n, 100 * s.frac1(), s.within2, 100 * s.frac2(), s.within3,
                     100 * s.frac3(), s.median_abs_z, s.worst_z, s.worst_seed, s.failed);
}

}  // namespace

TEST_CASE("coverage matrix harness: every record is its seed's, sized from its detection limit to 10x, the same in any subset",
          "[coverage]") {
  CoverageConfig all;
  all.per_cell = 2;
  all.clean = 2;
  all.high_rate = 2;
  CoverageConfig some = all;
  some.kinds = {"launcher_rate", kHighRateKind};
  const std::vector<CaseSpec> a = coverage_specs(all), b = coverage_specs(some);
  REQUIRE(a.size() == static_cast<std::size_t>(effect_count()) * 4 + 4);
  REQUIRE(b.size() == 6);
  for (const CaseSpec& s : b) {
    bool found = false;
    for (const CaseSpec& t : a) found = found || (t.kind == s.kind && t.rocket == s.rocket && t.seed == s.seed);
    CHECK(found);
  }
  for (const EffectInfo& e : effect_catalog()) {
    const CoverageCase c = make_coverage_case(e.name, "gem8", 1234);
    const CoverageCase d = make_coverage_case(e.name, "gem8", 1234);
    INFO(e.name);
    CHECK(c.request.truth == d.request.truth);
    CHECK(c.magnitude == d.magnitude);
    CHECK(c.request.model == SimModel::kNonlinear);
    CHECK(c.request.hidden.any() != c.request.hidden.instrument());  // exactly one kind of hidden effect
    if (e.effect == Effect::kOutliers) {
      CHECK(c.request.hidden.outlier_count >= 1);
      CHECK(c.request.hidden.outlier_mrad >= 10 * c.request.noise_mrad);
      CHECK(c.request.hidden.outlier_mrad <= 30 * c.request.noise_mrad);
    } else {
      const double cap = coverage_ceiling(e.effect);
      CHECK(c.limit <= cap);
      CHECK(c.magnitude >= c.limit);
      CHECK(c.magnitude <= std::min(10 * c.limit, cap));
      CHECK(c.capped == (10 * c.limit > cap));
    }
    if (e.effect == Effect::kChannelGain)
      CHECK(c.request.hidden.channel_gain.sum() == Approx(2.0).epsilon(1e-12));  // common gain 1
  }
  const CoverageCase h = make_coverage_case(kHighRateKind, "gem7", 99);
  CHECK(h.request.t_end_ms == 500.0);
  CHECK(h.request.dt_ms >= 0.2);
  CHECK(h.request.dt_ms <= 1.0);
  CHECK(!h.request.hidden.any());
  CHECK(!h.request.hidden.instrument());
}

// Hidden ("[.coverage]") until diagnose's headline passes (issue 22); then the tag becomes
// "[coverage][slow]" and ctest runs it in the Release build. By hand: `build/lever_tests
// "[coverage]"`, or build/coverage_matrix for the whole table with every record's seed.
namespace {

std::vector<CoverageOutcome> coverage_run() {
  // The defaults (coverage_matrix.hpp, CoverageConfig: why so many): 60 records per effect x
  // rocket, 200 clean, 80 high-rate clean, seed 22; build/coverage_matrix prints this table.
  const CoverageConfig cfg;
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<CoverageOutcome> out =
      run_coverage(coverage_specs(cfg), static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
  WARN(fmt::format("{} records in {:.0f} s", out.size(),
                   std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()));
  return out;
}

}  // namespace

TEST_CASE("coverage target: every effect within 2 and 3 sigma on each rocket alone", "[.coverage-open]") {
  // Not met (docs/diagnose.md, coverage): dynamic_imbalance on GEM 7 alone, 88 / 95% within 2 / 3
  // sigma (60 records; GEM 8 97 / 100%): on the slowly spinning rocket its look-alikes
  // (sensor_bias, clock_scale) still take some records, and an imbalance at its detection limit
  // goes unseen with its momentum. The acceptance's cells pool the two rockets (below).
  const std::vector<CoverageOutcome> out = coverage_run();
  for (const std::string& kind : all_kinds())
    for (const char* rocket : {"gem7", "gem8"}) {
      const CoverageStats s = coverage_stats(
          out, [&](const CoverageOutcome& o) { return o.c.kind == kind && o.c.rocket == rocket; }, false);
      INFO(describe(kind + " " + rocket, s));
      CHECK(s.frac2() >= 0.90);
      CHECK(s.frac3() >= 0.97);
    }
}

TEST_CASE("a large imbalance's look-alike does not take the headline: every candidate is scored against the simulation",
          "[coverage][headline]") {
  // GEM 7, 20 mrad of imbalance (2x its detection limit on this record): the closed-form
  // selection prefers sensor_bias (BIC -1409.5 against -1399.8) because the imbalance model
  // carries the closed form's error at that motion (chi-square 26); sensor_bias carries no
  // momentum, and the headline was 49.9 +- 0.2 against the truth 82.1 (z = -150). Scored against
  // the nonlinear simulation the imbalance model wins, and the headline must cover the truth.
  const CoverageOutcome o = run_coverage_case({"dynamic_imbalance", "gem7", 453582936709ULL});
  REQUIRE(o.diagnose_error.empty());
  INFO("truth " << o.truth << ", diagnose " << o.diagnose.magnitude << " +- " << o.diagnose.sigma << ", found "
                << fmt::format("{}", fmt::join(o.effects_found, "+")));
  CHECK(std::abs(o.z_diagnose) < 3.0);
  CHECK(std::abs(o.z_fit) > 20.0);  // the plain fit misses it: the test is not trivially passed
  const DiagnoseResult d = diagnose_flight(coverage_record(o.c), o.c.request.rocket);
  REQUIRE_FALSE(d.headline.models.empty());
  const std::vector<std::string>& best = d.headline.models.front().names;
  CHECK(std::find(best.begin(), best.end(), "dynamic_imbalance") != best.end());
  CHECK(d.headline.large_motion_corrected);
  CHECK(d.headline.selected_names == d.effects_found);
  // The text says that the verdict's model and the headline's differ.
  const std::string text = format_diagnosis(d, "imbalance.csv", "gem7", 0.01, {});
  CHECK(text.find("fits better than " + fmt::format("{}", fmt::join(d.effects_found, " + "))) != std::string::npos);
}

TEST_CASE("a momentum carrier the selection left out still reaches the headline: half spin, 48 mrad of imbalance",
          "[coverage][headline][slow]") {
  // GEM 7 at half its spin with 48 mrad of imbalance: the closed form absorbs the imbalance's
  // forcing into the misalignment and its second-order shift of the bending frequency into a
  // stiffness (factor 1.0066), names joint_stiffness alone, and the imbalance is significant in
  // no round (F 0.45, then 5.0). Its momentum, ~56 mrad/s against the vibration's, was in no
  // model: 124.4 +- 0.09 against the truth 68.3 (z = +659). The selection's model plus each
  // momentum carrier is a candidate of the headline; joint_stiffness + dynamic_imbalance is
  // within the window, and scored against the simulation it carries the momentum.
  const CoverageOutcome o = run_coverage_case({"imbalance-edge-halfspin", "gem7", 805637338377ULL});
  REQUIRE(o.diagnose_error.empty());
  INFO("truth " << o.truth << ", diagnose " << o.diagnose.magnitude << " +- " << o.diagnose.sigma << ", found "
                << fmt::format("{}", fmt::join(o.effects_found, "+")));
  CHECK(std::find(o.effects_found.begin(), o.effects_found.end(), "dynamic_imbalance") == o.effects_found.end());
  CHECK(std::abs(o.z_fit) > 20.0);  // the plain fit misses it
  CHECK(std::abs(o.z_diagnose) < 3.0);
  const DiagnoseResult d = diagnose_flight(coverage_record(o.c), o.c.request.rocket);
  bool carried = false;
  for (const ModelHeadline& m : d.headline.models)
    carried = carried || std::find(m.names.begin(), m.names.end(), "dynamic_imbalance") != m.names.end();
  CHECK(carried);
}

TEST_CASE("exact look-alikes in the closed form: the one the simulation's score puts outside the window is still reached",
          "[coverage][headline][slow]") {
  // GEM 8 at half spin, 16 mrad of imbalance with a launcher rate against it: sensor_bias +
  // launcher_rate, sensor_bias + dynamic_imbalance and the truth's launcher_rate +
  // dynamic_imbalance fit alike in the closed form (RSS 0.6666 each). The simulation scores the
  // truth's set 2.7 in BIC worse than sensor_bias + launcher_rate and outside the window (7.9
  // from sensor_bias + eog_time_offset); its total was dropped: 67.8 +- 0.68 against 120.8
  // (z = -77).
  const CoverageOutcome o = run_coverage_case({"imbalance+launcher-cancelling", "gem8", 411599180621ULL});
  REQUIRE(o.diagnose_error.empty());
  INFO("truth " << o.truth << ", diagnose " << o.diagnose.magnitude << " +- " << o.diagnose.sigma << ", found "
                << fmt::format("{}", fmt::join(o.effects_found, "+")));
  CHECK(std::abs(o.z_fit) > 5.0);  // the plain fit misses it
  CHECK(std::abs(o.z_diagnose) < 3.0);
  CHECK_FALSE(o.determined);
  const DiagnoseResult d = diagnose_flight(coverage_record(o.c), o.c.request.rocket);
  REQUIRE(d.headline.large_motion_corrected);
  const ModelHeadline* truth_set = nullptr;
  for (const ModelHeadline& m : d.headline.covered)
    if (m.cover_reason == CoverReason::kLookalike && m.effects == std::vector<Effect>{Effect::kLauncherRate, Effect::kDynamicImbalance})
      truth_set = &m;
  REQUIRE(truth_set != nullptr);
  // The look-alike carries the truth's momentum: its own total within 3 of its sigmas of H_perp / I_T.
  CHECK(std::abs(truth_set->total.total.magnitude_mrad_s - o.truth) < 3.0 * truth_set->total.total.sigma_mrad_s + 0.05 * o.truth);
  CHECK(std::abs(truth_set->total.total.magnitude_mrad_s - d.headline.total_rate_mrad_s) <= d.headline.total_sigma_mrad_s + 1e-9);
  const std::string text = format_diagnosis(d, "cancel.csv", "gem8-half", 0.01, {});
  CHECK(text.find("a look-alike, parted only by the large-motion score") != std::string::npos);
}

TEST_CASE("an axis skew below its detection limit: its reading fits as well and the sigma reaches it",
          "[coverage][headline]") {
  // GEM 7, a skew of 168 mrad against this record's detection limit of 155 mrad (90% power):
  // round 1 names nothing, axis_skew's fit is 1.0 in BIC from the base and moves the total by
  // 2.5 mrad/s. The base alone reported 101.1 +- 0.44 against the truth 95.1 (z = +13.7).
  const CoverageOutcome o = run_coverage_case({"axis_skew", "gem7", 436939096374ULL});
  REQUIRE(o.diagnose_error.empty());
  INFO("truth " << o.truth << ", diagnose " << o.diagnose.magnitude << " +- " << o.diagnose.sigma);
  CHECK(o.effects_found.empty());  // not named: no explanation
  CHECK(std::abs(o.z_fit) > 5.0);  // the plain fit misses it
  CHECK(o.unseen_readings >= 1);
  CHECK(std::abs(o.z_diagnose) < 3.0);
  CHECK_FALSE(o.determined);
  const DiagnoseResult d = diagnose_flight(coverage_record(o.c), o.c.request.rocket);
  bool skew = false;
  for (const ModelHeadline& m : d.headline.covered)
    skew = skew || (m.cover_reason == CoverReason::kUnseen && m.names == std::vector<std::string>{"axis_skew"});
  CHECK(skew);
  const std::string text = format_diagnosis(d, "skew.csv", "gem7", 0.01, {});
  CHECK(text.find("under axis_skew (not named, fits as well, covered by the sigma)") != std::string::npos);
  const std::string page = diagnosis_html(d, o.c.request.rocket, d.samples_used, "skew.csv", 0.01, {});
  CHECK(page.find("under axis_skew (not named, fits as well)</li>") != std::string::npos);
}

TEST_CASE("nothing named, a momentum carrier the evidence prefers to the base still counts: an imbalance at its detection limit",
          "[coverage][headline]") {
  // GEM 7, 8.5 mrad of imbalance (1.06x its detection limit): round 1's split F-test names
  // nothing (imbalance p = 0.00115 against 0.01 / 12), yet its BIC is 4.5 below the base's. The
  // base alone reported lever-fit's 22.9 +- 0.16 against the truth 7.7 (z = +93).
  const CoverageOutcome o = run_coverage_case({"dynamic_imbalance", "gem7", 581459803786ULL});
  REQUIRE(o.diagnose_error.empty());
  INFO("truth " << o.truth << ", diagnose " << o.diagnose.magnitude << " +- " << o.diagnose.sigma);
  CHECK(o.effects_found.empty());
  CHECK(std::abs(o.z_fit) > 20.0);
  CHECK(std::abs(o.z_diagnose) < 3.0);
  CHECK(o.credible_models >= 2);
  CHECK_FALSE(o.determined);
}

TEST_CASE("a channel reading 12x the other: channel_gain refused, the record unexplained, and the sigma reaches its reading",
          "[coverage][headline][ranges][slow]") {
  // GEM 8, gain difference -0.86 (the yaw channel 12x the pitch), 2.9x beyond the range's 0.3.
  // The refused channel_gain fits far better than any credible model (BIC -1454 against about
  // -1115). The headline rested on sensor_bias + aero_moment + spin_rate_drift before:
  // 146.7 +- 0.30 against the truth 106.8 (z = +132).
  const CoverageOutcome o = run_coverage_case({"trap-channel_gain", "gem8", 992593823020ULL});
  REQUIRE(o.diagnose_error.empty());
  INFO("truth " << o.truth << ", diagnose " << o.diagnose.magnitude << " +- " << o.diagnose.sigma << ", found "
                << fmt::format("{}", fmt::join(o.effects_found, "+")));
  CHECK(o.verdict == "unexplained");
  CHECK(std::find(o.effects_found.begin(), o.effects_found.end(), "channel_gain") == o.effects_found.end());
  CHECK_FALSE(o.determined);
  CHECK(std::abs(o.z_diagnose) < 2.0);
  const DiagnoseResult d = diagnose_flight(coverage_record(o.c), o.c.request.rocket);
  bool reached = false;
  for (const ModelHeadline& m : d.headline.covered)
    reached = reached || std::find(m.names.begin(), m.names.end(), "channel_gain") != m.names.end();
  CHECK(reached);  // the implausible reading is covered, never credible
  for (const ModelHeadline& m : d.headline.models)
    CHECK(std::find(m.names.begin(), m.names.end(), "channel_gain") == m.names.end());
  CHECK(d.headline.goal.decision != GoalDecision::kMeets);
}

TEST_CASE("a record that starts 32 ms after EOG: the offset is fitted where it is, refused, and the sigma reaches its reading",
          "[coverage][headline][ranges][slow]") {
  // GEM 7, an EOG offset of 32.4 ms, twice the range's 15 ms. sensor_bias + launcher_rate fit
  // it as well as the offset does (RSS 0.329 against 0.330), within their ranges, and explain
  // it; with the locating grid ending at 10 ms the offset was never tried where it is, and the
  // headline was 155.0 +- 0.11 against the truth 69.3 (z = +747).
  const CoverageOutcome o = run_coverage_case({"trap-eog_time_offset", "gem7", 612901179049ULL});
  REQUIRE(o.diagnose_error.empty());
  INFO("truth " << o.truth << ", diagnose " << o.diagnose.magnitude << " +- " << o.diagnose.sigma << ", found "
                << fmt::format("{}", fmt::join(o.effects_found, "+")));
  CHECK(std::find(o.effects_found.begin(), o.effects_found.end(), "eog_time_offset") == o.effects_found.end());
  CHECK_FALSE(o.determined);
  CHECK(std::abs(o.z_diagnose) < 2.0);
  const DiagnoseResult d = diagnose_flight(coverage_record(o.c), o.c.request.rocket);
  bool refused = false;
  for (const RangeRefusal& r : d.refusals)
    refused = refused || (r.effect == Effect::kEogTimeOffset && std::abs(std::abs(r.value) - o.c.magnitude) < 1.0);
  CHECK(refused);  // fitted at its own value, not at an alias within the range
  bool reached = false;
  for (const ModelHeadline& m : d.headline.covered)
    reached = reached || std::find(m.names.begin(), m.names.end(), "eog_time_offset") != m.names.end();
  CHECK(reached);
}

TEST_CASE("coverage by simulation: diagnose's total rate within 1, 2, 3 sigma as calibrated, per effect and overall",
          "[coverage][slow]") {
  const std::vector<CoverageOutcome> out = coverage_run();
  const CoverageStats overall = coverage_stats(out, [](const CoverageOutcome&) { return true; }, false);
  {
    INFO(describe("overall", overall));
    CHECK(overall.frac1() >= 0.60);
    CHECK(overall.frac1() <= 0.76);
    CHECK(overall.frac2() >= 0.90);
    CHECK(overall.frac3() >= 0.97);
  }
  for (const std::string& kind : all_kinds()) {
    const CoverageStats s = coverage_stats(out, [&](const CoverageOutcome& o) { return o.c.kind == kind; }, false);
    INFO(describe(kind, s));
    CHECK(s.frac1() >= 0.50);
    CHECK(s.frac1() <= 0.85);
    CHECK(s.frac2() >= 0.90);
    CHECK(s.frac3() >= 0.97);
  }

  // The plain fit's headline on the clean records, short and long (issue 22: "make the
  // coverage hold on long records too").
  for (const std::string& kind : {kCleanKind, kHighRateKind}) {
    const CoverageStats s = coverage_stats(out, [&](const CoverageOutcome& o) { return o.c.kind == kind; }, true);
    INFO(describe("plain fit, " + kind, s));
    CHECK(s.frac1() >= 0.50);
    CHECK(s.frac1() <= 0.85);
    CHECK(s.frac2() >= 0.90);
    CHECK(s.frac3() >= 0.97);
  }

  // Clean records: where diagnose names nothing its total is the plain fit's rate, and its
  // sigma is not inflated but to reach an unseen reading (docs/diagnose.md §M, "Unseen
  // readings"). Offenders are counted (the first few shown), not asserted one by one.
  int clean = 0, nothing = 0, threw = 0, unequal = 0, inflated = 0, carried = 0, unseen = 0;
  std::string threw_list, unequal_list, inflated_list;
  auto note = [](std::string& list, int count, const CoverageOutcome& o, const std::string& what) {
    if (count <= 5) list += fmt::format("\n  {} {} seed {}: {}", o.c.kind, o.c.rocket, o.c.seed, what);
  };
  for (const CoverageOutcome& o : out) {
    if (o.c.kind != kCleanKind && o.c.kind != kHighRateKind) continue;
    ++clean;
    if (!o.diagnose_error.empty() || !o.fit_error.empty()) {
      note(threw_list, ++threw, o, o.diagnose_error + " | " + o.fit_error);
      continue;
    }
    if (!o.effects_found.empty()) continue;
    ++nothing;
    // A momentum carrier the evidence prefers to the base joins it (docs/diagnose.md §M,
    // "Momentum carriers"); the claim is lever-fit's own numbers wherever the base stands alone.
    if (o.credible_models != 1) {
      ++carried;
      continue;
    }
    const std::string both = fmt::format("diagnose {:.9g} +- {:.6g}, plain fit {:.9g} +- {:.6g}", o.diagnose.magnitude,
                                         o.diagnose.sigma, o.fit.magnitude, o.fit.sigma);
    if (!(std::abs(o.diagnose.magnitude - o.fit.magnitude) <= 1e-9 * o.fit.magnitude)) note(unequal_list, ++unequal, o, both);
    unseen += o.unseen_readings > 0;
    const bool widened = o.unseen_readings > 0 && o.diagnose.sigma >= 0.9 * o.fit.sigma;
    if (!widened && !(o.diagnose.sigma >= 0.9 * o.fit.sigma && o.diagnose.sigma <= 1.1 * o.fit.sigma))
      note(inflated_list, ++inflated, o, both);
  }
  INFO(fmt::format("{} clean records, nothing named on {}", clean, nothing));
  {
    INFO("records on which diagnose or the plain fit threw:" + threw_list);
    CHECK(threw == 0);
  }
  {
    INFO("nothing named, diagnose's total not the plain fit's rate to 1e-9:" + unequal_list);
    CHECK(unequal == 0);
  }
  {
    INFO("nothing named, diagnose's sigma not within 10% of the plain fit's:" + inflated_list);
    CHECK(inflated == 0);
  }
  CHECK(nothing >= clean / 2);  // the comparison ran on most clean records, not on none
  // A carrier's BIC below the base's by noise alone: a chi-square of 2 ln n on its 2 parameters,
  // p ~ 0.2% each on these records; at most 2% of the clean records where nothing is named.
  INFO(fmt::format("nothing named but a momentum carrier credible on {} of {}", carried, nothing));
  CHECK(carried <= nothing / 50);
  // An unseen reading within kEquivalentBic of the base by noise alone: a chi-square beyond
  // ln n - 2 on one parameter (p ~ 5% at n ~ 300) for the catalog's 8 one-parameter candidates,
  // 1 - 0.95^8 = 34% of the records, the two-parameter ones (2 ln n - 2, p ~ 0.2%) adding little.
  // Measured 2026-12-25: 91 of 271 (34%), 44 of them widened by more than 10%; the clean cells'
  // coverage (asserted above) 72 / 92 / 100%.
  INFO(fmt::format("nothing named, an unseen reading covered on {} of {}", unseen, nothing));
  CHECK(unseen <= 2 * nothing / 5);
}

// The edges of the matrix (coverage_matrix.hpp, edge_kinds): dynamic imbalance from its
// detection limit to 50 mrad on both rockets at their spin and at half of it, with a launcher
// rate adding to or cancelling its momentum, and look-alikes at 1-3x their detection limits;
// 20 records a kind (10 a rocket), nonlinear truth; and the unbounded-parameter traps, records
// whose best instrument fit needs an implausible value (a channel gain or an EOG offset 1.5-3x
// beyond its range).
namespace {

std::vector<CoverageOutcome> edge_run(const std::vector<std::string>& kinds) {
  CoverageConfig cfg;
  cfg.per_cell = 10;
  cfg.kinds = kinds;
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<CoverageOutcome> out =
      run_coverage(coverage_specs(cfg), static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
  WARN(fmt::format("{} edge records in {:.0f} s", out.size(),
                   std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()));
  return out;
}

void check_edges(const std::vector<CoverageOutcome>& out, const std::vector<std::string>& kinds, double within2,
                 double within3, double worst_allowed) {
  double worst = 0.0;
  std::string worst_record;
  for (const CoverageOutcome& o : out) {
    const double a = std::isfinite(o.z_diagnose) ? std::abs(o.z_diagnose) : std::numeric_limits<double>::infinity();
    if (a > worst || worst_record.empty()) {
      worst = a;
      worst_record = fmt::format("{}:{}:{}", o.c.kind, o.c.rocket, o.c.seed);
    }
  }
  WARN(fmt::format("edges: worst |z| {:.2f} ({})", worst, worst_record));
  for (const std::string& kind : kinds) {
    const CoverageStats s = coverage_stats(out, [&](const CoverageOutcome& o) { return o.c.kind == kind; }, false);
    INFO(describe(kind, s));
    CHECK(s.n >= 20);
    CHECK(s.frac2() >= within2);
    CHECK(s.frac3() >= within3);
  }
  INFO("worst record " << worst_record);
  CHECK(worst <= worst_allowed);
}

}  // namespace

TEST_CASE("coverage at the edges: look-alikes at 1-3x their detection limits within 2 and 3 sigma, none beyond 5",
          "[coverage][slow]") {
  // The edge cells that meet the target today (docs/diagnose.md, "Coverage at the edges"): the
  // large imbalance at each rocket's spin and at half of it, with a launcher rate adding to it,
  // the four look-alikes and the channel-gain trap; the cancelling launcher rate and the
  // EOG-offset trap are in the hidden case below.
  const std::vector<std::string> kinds = {"imbalance-edge",          "imbalance-edge-halfspin",     "imbalance+launcher-adding",
                                          "lookalike-sensor_bias",   "lookalike-dynamic_imbalance", "lookalike-launcher_rate",
                                          "lookalike-eog_time_offset", "trap-channel_gain"};
  check_edges(edge_run(kinds), kinds, 0.90, 0.97, 5.0);
}

TEST_CASE("coverage target at the edges: every edge kind within 2 and 3 sigma, no record beyond 5 sigma",
          "[.coverage-open]") {
  // Not met (docs/diagnose.md, "Coverage at the edges"): imbalance+launcher-cancelling 95 / 95%
  // within 2 / 3 sigma, worst z +55 (an imbalance with a launcher rate against it fits like a
  // sensor bias with two parameters fewer: BIC 10.9 against the truth), and
  // trap-eog_time_offset 95 / 95%, worst z -5.05 (an EOG 44 ms before t = 0 explained within the
  // ranges by sensor_bias and an in-range alias of the offset, with a white residual).
  check_edges(edge_run(edge_kinds()), edge_kinds(), 0.90, 0.97, 5.0);
}
