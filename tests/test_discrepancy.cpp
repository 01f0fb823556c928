// The discrepancy workflow on flights with hidden effects (issue 4's acceptance matrix).
// Every flight is made by the nonlinear simulation (an independent formulation of the
// physics, with the effect built into the truth) plus Gaussian noise; the workflow sees only
// the samples.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "lever/app/cli_diagnose.hpp"
#include "lever/estimation/discrepancy.hpp"
#include "lever/estimation/headline.hpp"
#include "lever/sim/simulate.hpp"
#include "lever/report/diagnosis_report.hpp"
#include "lever/report/flight.hpp"

using namespace lever;

#include "support/diagnose_matrix.hpp"

TEST_CASE("diagnose names the hidden effect, fits it to its truth and closes the gap", "[discrepancy][slow]") {
  const std::vector<Flight> flights = effect_flights();
  std::map<std::string, int> right_per_effect, total_per_effect;
  int right = 0;
  for (const Flight& f : flights) {
    const FitSamples samples = simulate(f);
    const DiagnoseResult res = diagnose(rocket_preset(f.rocket), samples);
    const ExtendedFit& base = res.steps.front().fit;
    const ExtendedFit& last = res.final_step().fit;
    const bool named = res.effects_found.size() == 1 && res.effects_found[0] == f.effects[0];
    INFO(f.rocket << " seed " << f.seed << " hidden " << f.effects[0] << ": found ["
                  << (res.effects_found.empty() ? std::string("none") : res.effects_found[0])
                  << (res.effects_found.size() > 1 ? ", ..." : "") << "], base rms "
                  << std::hypot(base.pitch_rms_mrad, base.yaw_rms_mrad) / std::sqrt(2.0) << " final rms "
                  << std::hypot(last.pitch_rms_mrad, last.yaw_rms_mrad) / std::sqrt(2.0));
    // The matrix is only meaningful when each effect is visible: base RMS >= 3 x noise.
    CHECK(std::hypot(base.pitch_rms_mrad, base.yaw_rms_mrad) / std::sqrt(2.0) >= 3.0 * f.noise_mrad);
    total_per_effect[f.effects[0]] += 1;
    if (named) {
      ++right;
      right_per_effect[f.effects[0]] += 1;
      CHECK(last.pitch_rms_mrad < 1.3 * f.noise_mrad);
      CHECK(last.yaw_rms_mrad < 1.3 * f.noise_mrad);
      for (const auto& [name, value] : f.truth) {
        INFO(name << " = " << last.value(name) << " +- " << last.sigma_of(name) << ", truth " << value);
        CHECK(std::abs(last.value(name) - value) < 3.0 * last.sigma_of(name));
      }
    }
  }
  INFO("named right: " << right << " of " << flights.size());
  CHECK(right >= static_cast<int>(std::ceil(0.9 * static_cast<double>(flights.size()))));
  for (const auto& [effect, total] : total_per_effect) {
    INFO(effect << ": " << right_per_effect[effect] << " of " << total);
    CHECK(right_per_effect[effect] >= 2);
  }
}

TEST_CASE("diagnose names nothing on clean flights", "[discrepancy][slow]") {
  int clean_named_nothing = 0, total = 0;
  for (const char* rocket : {"gem8", "gem7"}) {
    for (std::uint64_t seed : {101, 102, 103, 104}) {
      Flight f;
      f.rocket = rocket;
      f.seed = seed;
      f.dt_ms = seed % 2 == 0 ? 2.0 : 1.5;
      f.jitter = seed >= 103;
      const DiagnoseResult res = diagnose(rocket_preset(rocket), simulate(f));
      INFO(rocket << " seed " << seed << " found " << res.effects_found.size() << " effect(s)"
                  << (res.effects_found.empty() ? std::string() : ": " + res.effects_found[0]));
      CHECK(res.effects_found.empty());
      clean_named_nothing += res.effects_found.empty() ? 1 : 0;
      ++total;
      // The base model is then complete: residuals consistent with the noise.
      CHECK(res.final_step().fit.noise_mrad < 1.2 * f.noise_mrad);
    }
  }
  CHECK(clean_named_nothing >= static_cast<int>(std::ceil(0.9 * total)));
}

TEST_CASE("diagnose names both of two hidden effects", "[discrepancy][slow]") {
  const auto cases = two_hidden_effect_flights();
  for (const auto& [flight, expected] : cases) {
    const DiagnoseResult res = diagnose(rocket_preset(flight.rocket), simulate(flight));
    std::vector<std::string> found = res.effects_found;
    std::sort(found.begin(), found.end());
    std::string text;
    for (const auto& s : found) text += s + " ";
    INFO("found: " << text);
    CHECK(found == expected);
  }
}

TEST_CASE("residual diagnostics locate the disagreement of a stiffness error", "[discrepancy]") {
  Flight f;
  f.rocket = "gem8";
  f.seed = 301;
  f.hidden.stiffness_factor = 1.1;
  const FitSamples samples = simulate(f);
  const ExtendedModel base(rocket_preset("gem8"), {});
  const ExtendedFit fit = fit_extended(base, samples, base.neutral_theta(Params::Zero()));
  const ResidualDiagnostics d = diagnose_residuals(rocket_preset("gem8"), samples, fit, f.noise_mrad);
  CHECK_FALSE(d.windows.empty());          // the residuals leave the 3-sigma band
  CHECK(d.ljung_box.p_value < 1e-6);       // and are far from white
  REQUIRE_FALSE(d.lines.empty());
  // The dominant line is the bending vibration (about 92.5 Hz from the ground, or a spin
  // combination of it): a wrong stiffness is a wrong bending frequency.
  CHECK(d.lines.front().relation.find("bending") != std::string::npos);
}

// ---- issue 10: the verdict, the instrument effects, look-alikes --------------------------

namespace {

// A leftover that no catalog effect makes, added to the samples (pitch, yaw) after simulation.
struct Extra {
  double line_hz = 0.0;
  Eigen::Vector2d line_mrad = Eigen::Vector2d::Zero();  // amplitude in pitch, yaw
  double drift_mrad = 0.0;                              // warm-up drift of the pitch zero
  double drift_tau_ms = 60.0;
};

FitSamples with_extra(FitSamples s, const Extra& e) {
  auto add = [&](ChannelSamples& ch, double line_mrad, double drift_mrad) {
    for (std::size_t i = 0; i < ch.size(); ++i) {
      const double t = ch.t_s[i];
      ch.value_mrad[i] += line_mrad * std::sin(2 * std::numbers::pi * e.line_hz * t + 0.3);
      // 1 - exp(-t / tau): a zero that settles, not a constant offset (which is sensor_bias).
      ch.value_mrad[i] += drift_mrad * (1.0 - std::exp(-t / (e.drift_tau_ms * 1e-3)));
    }
  };
  add(s.pitch, e.line_mrad.x(), e.drift_mrad);
  add(s.yaw, e.line_mrad.y(), 0.0);
  return s;
}

bool contains(const std::vector<std::string>& v, const std::string& x) {
  return std::find(v.begin(), v.end(), x) != v.end();
}

Flight clean_flight(const std::string& rocket, std::uint64_t seed, double dt_ms, bool jitter, double noise_mrad) {
  Flight f;
  f.rocket = rocket;
  f.seed = seed;
  f.dt_ms = dt_ms;
  f.jitter = jitter;
  f.noise_mrad = noise_mrad;
  return f;
}

}  // namespace

TEST_CASE("verdict: a clean record is complete, a 17 Hz mount vibration is unexplained and located",
          "[discrepancy]") {
  const Flight f = clean_flight("gem8", 401, 2.0, false, 0.05);
  const FitSamples clean = simulate(f);
  const DiagnoseResult ok = diagnose(rocket_preset("gem8"), clean);
  CHECK(ok.verdict == Verdict::kComplete);
  CHECK(ok.effects_found.empty());

  // The case: a strong line unrelated to the model in both channels.
  Extra e;
  e.line_hz = 17.0;
  e.line_mrad = {0.3, 0.3};
  DiagnoseOptions opt;
  opt.noise_mrad = f.noise_mrad;
  const DiagnoseResult bad = diagnose(rocket_preset("gem8"), with_extra(clean, e), opt);
  CHECK(bad.verdict == Verdict::kUnexplained);
  REQUIRE_FALSE(bad.unexplained.lines.empty());
  const LeftoverLine& line = bad.unexplained.lines.front();
  CHECK(line.frequency_hz == Approx(17.0).margin(1.0 / 0.25));  // within the resolution 1/T
  CHECK(line.channels.size() == 2);
  CHECK_FALSE(line.model_frequency);
  CHECK(line.amplitude_mrad == Approx(0.3).epsilon(0.3));  // the injected amplitude
  CHECK(contains(bad.unexplained.failed_checks, "lines"));
  CHECK(contains(bad.unexplained.failed_checks, "noise"));  // 0.3 mrad left against 0.05 stated
  CHECK_FALSE(bad.unexplained.causes.empty());
}

TEST_CASE("outliers: gross isolated samples are named, left out, and the gap closes", "[discrepancy]") {
  Flight f = clean_flight("gem8", 402, 2.0, false, 0.05);
  f.hidden.outlier_count = 3;
  f.hidden.outlier_mrad = 1.5;  // 30 sigma
  const FitSamples s = simulate(f);
  Flight no = f;
  no.hidden.outlier_count = 0;
  const FitSamples truth = simulate(no);  // the same noise without the defects
  std::vector<std::pair<std::string, double>> injected;
  for (std::size_t i = 0; i < s.pitch.size(); ++i) {
    if (s.pitch.value_mrad[i] != truth.pitch.value_mrad[i]) injected.emplace_back("pitch", s.pitch.time_ms[i]);
    if (s.yaw.value_mrad[i] != truth.yaw.value_mrad[i]) injected.emplace_back("yaw", s.yaw.time_ms[i]);
  }
  REQUIRE(injected.size() == 3);
  const DiagnoseResult r = diagnose(rocket_preset("gem8"), s);
  CHECK(r.effects_found == std::vector<std::string>{"outliers"});
  REQUIRE(r.outliers.size() == 3);
  for (const auto& o : r.outliers)
    CHECK(std::find(injected.begin(), injected.end(), std::make_pair(o.channel, o.time_ms)) != injected.end());
  CHECK(r.verdict == Verdict::kExplained);
  CHECK(r.steps.size() == 2);
  CHECK(r.final_step().fit.noise_mrad < 1.2 * f.noise_mrad);
  CHECK(r.steps.front().fit.noise_mrad > 2.0 * f.noise_mrad);  // before: the defects dominate
}

namespace {

struct InstrumentCase {
  Flight flight;
  std::string effect;
  std::string parameter;  // fitted parameter and its truth (none for outliers)
  double truth = 0.0;
};

std::vector<InstrumentCase> instrument_cases() {
  std::vector<InstrumentCase> v;
  auto add = [&](std::string rocket, std::string effect, std::string param, double truth, HiddenEffects h, double dt,
                 bool jitter, std::uint64_t seed, double noise) {
    Flight f = clean_flight(rocket, seed, dt, jitter, noise);
    f.hidden = h;
    f.effects = {effect};
    v.push_back({f, effect, param, truth});
  };
  HiddenEffects h;
  h = {};
  h.clock_scale = 0.015;
  add("gem8", "clock_scale", "clock_scale", 0.015, h, 2.0, false, 501, 0.05);
  h = {};
  h.clock_scale = -0.01;
  add("gem7", "clock_scale", "clock_scale", -0.01, h, 1.5, true, 502, 0.05);
  h = {};
  h.clock_scale = 0.02;
  add("gem8", "clock_scale", "clock_scale", 0.02, h, 2.5, true, 503, 0.03);

  // g = (P - Y) / (P + Y); the common gain (P + Y) / 2 is not seen (docs §10). Only the
  // oscillating part of the motion shows g: a planar drift is mirrored onto itself.
  h = {};
  h.channel_gain = {1.2, 0.8};
  add("gem8", "channel_gain", "gain_difference", 0.2, h, 2.0, false, 511, 0.05);
  h = {};
  h.channel_gain = {1.0, 1.4};
  add("gem7", "channel_gain", "gain_difference", -0.4 / 2.4, h, 1.5, true, 512, 0.02);
  h = {};
  h.channel_gain = {0.8, 1.1};
  add("gem8", "channel_gain", "gain_difference", -0.3 / 1.9, h, 2.5, true, 513, 0.02);

  h = {};
  h.axis_skew_mrad = 300.0;
  add("gem8", "axis_skew", "axis_skew_mrad", 300.0, h, 2.0, false, 521, 0.05);
  h = {};
  h.axis_skew_mrad = -300.0;
  add("gem7", "axis_skew", "axis_skew_mrad", -300.0, h, 1.5, true, 522, 0.02);
  h = {};
  h.axis_skew_mrad = 200.0;
  add("gem8", "axis_skew", "axis_skew_mrad", 200.0, h, 2.5, true, 523, 0.02);

  h = {};
  h.outlier_count = 3;
  h.outlier_mrad = 1.0;
  add("gem8", "outliers", "", 0.0, h, 2.0, false, 531, 0.05);
  h = {};
  h.outlier_count = 2;
  h.outlier_mrad = 0.8;
  add("gem7", "outliers", "", 0.0, h, 1.5, true, 532, 0.04);
  h = {};
  h.outlier_count = 5;
  h.outlier_mrad = 0.6;
  add("gem8", "outliers", "", 0.0, h, 2.5, true, 533, 0.05);
  return v;
}

}  // namespace

TEST_CASE("instrument effects are named, fitted to their truth, and close the gap", "[discrepancy][slow]") {
  std::map<std::string, int> right;
  for (const InstrumentCase& c : instrument_cases()) {
    const FitSamples samples = simulate(c.flight);
    const DiagnoseResult r = diagnose(rocket_preset(c.flight.rocket), samples);
    const ExtendedFit& base = r.steps.front().fit;
    const ExtendedFit& last = r.final_step().fit;
    std::string found;
    for (const auto& n : r.effects_found) found += n + " ";
    INFO(c.flight.rocket << " seed " << c.flight.seed << " hidden " << c.effect << ": found [" << found << "] verdict "
                         << verdict_name(r.verdict) << ", base noise " << base.noise_mrad << " final "
                         << last.noise_mrad);
    CHECK(base.noise_mrad > 1.4 * c.flight.noise_mrad);  // the effect is visible
    const bool named = r.effects_found == std::vector<std::string>{c.effect};
    CHECK(named);
    if (!named) continue;
    right[c.effect] += 1;
    CHECK(r.verdict == Verdict::kExplained);
    CHECK(last.pitch_rms_mrad < 1.3 * c.flight.noise_mrad);
    CHECK(last.yaw_rms_mrad < 1.3 * c.flight.noise_mrad);
    if (!c.parameter.empty()) {
      INFO(c.parameter << " = " << last.value(c.parameter) << " +- " << last.sigma_of(c.parameter) << ", truth "
                       << c.truth);
      CHECK(std::abs(last.value(c.parameter) - c.truth) < 3.0 * last.sigma_of(c.parameter));
    } else {
      // Exactly the displaced samples that the irregular sampling kept: those that differ from
      // the same record simulated without the defects.
      Flight no = c.flight;
      no.hidden.outlier_count = 0;
      const FitSamples truth = simulate(no);
      std::vector<std::pair<std::string, double>> injected, named_samples;
      for (std::size_t i = 0; i < samples.pitch.size(); ++i)
        if (samples.pitch.value_mrad[i] != truth.pitch.value_mrad[i]) injected.emplace_back("pitch", samples.pitch.time_ms[i]);
      for (std::size_t i = 0; i < samples.yaw.size(); ++i)
        if (samples.yaw.value_mrad[i] != truth.yaw.value_mrad[i]) injected.emplace_back("yaw", samples.yaw.time_ms[i]);
      for (const auto& o : r.outliers) named_samples.emplace_back(o.channel, o.time_ms);
      std::sort(injected.begin(), injected.end());
      std::sort(named_samples.begin(), named_samples.end());
      CHECK_FALSE(injected.empty());
      CHECK(named_samples == injected);
    }
  }
  for (const char* e : {"clock_scale", "channel_gain", "axis_skew", "outliers"}) {
    INFO(e);
    CHECK(right[e] == 3);
  }
}

TEST_CASE("causes outside the catalog end unexplained, with the leftover described", "[discrepancy][slow]") {
  struct Case {
    Flight flight;
    Extra extra;
    bool line;  // the leftover is a line (else a drift)
  };
  std::vector<Case> cases;
  auto add = [&](Flight f, double hz, Eigen::Vector2d amp, double drift, double tau_ms) {
    Extra e;
    e.line_hz = hz;
    e.line_mrad = amp;
    e.drift_mrad = drift;
    e.drift_tau_ms = tau_ms;
    cases.push_back({f, e, hz > 0});
  };
  add(clean_flight("gem8", 601, 2.0, false, 0.05), 17.0, {0.3, 0.3}, 0.0, 60.0);
  add(clean_flight("gem7", 602, 1.5, true, 0.05), 31.0, {0.2, 0.0}, 0.0, 60.0);
  add(clean_flight("gem8", 603, 2.5, false, 0.03), 45.0, {0.0, 0.15}, 0.0, 60.0);
  add(clean_flight("gem7", 604, 2.0, false, 0.05), 8.0, {0.25, 0.25}, 0.0, 60.0);
  add(clean_flight("gem8", 605, 2.0, false, 0.05), 0.0, {0.0, 0.0}, 0.6, 60.0);
  add(clean_flight("gem7", 606, 2.0, true, 0.04), 0.0, {0.0, 0.0}, -0.5, 100.0);
  int closed = 0;
  for (const Case& c : cases) {
    const FitSamples samples = with_extra(simulate(c.flight), c.extra);
    const DiagnoseResult r = diagnose(rocket_preset(c.flight.rocket), samples);
    std::string found;
    for (const auto& n : r.effects_found) found += n + " ";
    std::string failed;
    for (const auto& n : r.unexplained.failed_checks) failed += n + " ";
    INFO(c.flight.rocket << " seed " << c.flight.seed << " line " << c.extra.line_hz << " Hz drift "
                         << c.extra.drift_mrad << ": found [" << found << "] verdict " << verdict_name(r.verdict)
                         << " failed [" << failed << "]");
    if (r.verdict != Verdict::kUnexplained) {
      ++closed;
      continue;
    }
    CHECK_FALSE(r.unexplained.causes.empty());
    if (c.line) {
      REQUIRE_FALSE(r.unexplained.lines.empty());
      // The injected line is among those left, at its frequency within the resolution 1.5/T
      // (whether it is called a model frequency depends on the rocket: GEM 7 spins at 7.5 Hz).
      const bool seen = std::any_of(r.unexplained.lines.begin(), r.unexplained.lines.end(), [&](const auto& l) {
        return std::abs(l.frequency_hz - c.extra.line_hz) < 1.5 / 0.25;
      });
      CHECK(seen);
    }
  }
  INFO("closed by a catalog effect with a passing residual: " << closed << " of " << cases.size());
  CHECK(closed <= 1);
}

TEST_CASE("clean records: at most 2% name an effect, at most 2% are unexplained", "[discrepancy][slow]") {
  // 104 records: GEM 7 and GEM 8; dense (100-200 samples per channel) and sparse (20-30,
  // irregular); noise 0.02-0.1 mrad. Nonlinear simulation, so the linear model is not exact.
  std::mt19937_64 rng(4242);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int named = 0, unexplained = 0, total = 0;
  std::string log;
  for (int i = 0; i < 104; ++i) {
    const bool gem8 = i % 2 == 0, sparse = (i / 2) % 2 == 1;
    const int per_channel = sparse ? 20 + static_cast<int>(u(rng) * 11) : 100 + static_cast<int>(u(rng) * 101);
    const double noise = 0.02 + 0.08 * u(rng);
    Flight f = clean_flight(gem8 ? "gem8" : "gem7", 1000 + static_cast<std::uint64_t>(i),
                            250.0 / (per_channel - 1) * (sparse ? 0.7 : 1.0), sparse, noise);
    const DiagnoseResult r = diagnose(rocket_preset(f.rocket), simulate(f));
    ++total;
    if (!r.effects_found.empty()) {
      ++named;
      log += fmt::format("{} seed {} named {}; ", f.rocket, f.seed, r.effects_found.front());
    }
    if (r.verdict == Verdict::kUnexplained) {
      ++unexplained;
      std::string failed;
      for (const auto& n : r.unexplained.failed_checks) failed += n + " ";
      log += fmt::format("{} seed {} unexplained [{}]; ", f.rocket, f.seed, failed);
    }
  }
  INFO(log);
  INFO("named " << named << " of " << total << ", unexplained " << unexplained << " of " << total);
  CHECK(named <= static_cast<int>(0.02 * total));
  CHECK(unexplained <= static_cast<int>(0.02 * total));
  WARN("clean records: named " << named << " of " << total << ", unexplained " << unexplained);
}

TEST_CASE("a gain or a rotation common to both channels is absorbed exactly by the base model", "[discrepancy]") {
  // docs/diagnose.md §10-§11: the model is linear in its six parameters and has no preferred
  // transverse direction, so both change nothing the fit can see, only the estimates.
  SimRequest req;
  req.rocket = rocket_preset("gem8");
  req.truth = test::paper_gem8_lsq();
  req.dt_ms = 2.0;
  req.hidden.channel_gain = {1.1, 1.1};
  const FitSamples gained = select_samples(simulate_flight(req));
  const ExtendedModel base(req.rocket, {});
  const ExtendedFit f = fit_extended(base, gained, base.neutral_theta(Params::Zero()));
  CHECK(f.noise_mrad < 1e-6);
  for (int j = 0; j < kNumParams; ++j) CHECK(f.theta(j) == Approx(1.1 * 1e3 * req.truth(j)).epsilon(1e-6));

  req.hidden = {};
  FitSamples turned = select_samples(simulate_flight(req));
  const double phi = 0.3;  // both axes turned by 0.3 rad about the launch line
  for (std::size_t i = 0; i < turned.pitch.size(); ++i) {
    const double p = turned.pitch.value_mrad[i], y = turned.yaw.value_mrad[i];
    turned.pitch.value_mrad[i] = std::cos(phi) * p - std::sin(phi) * y;
    turned.yaw.value_mrad[i] = std::sin(phi) * p + std::cos(phi) * y;
  }
  const ExtendedFit r = fit_extended(base, turned, base.neutral_theta(Params::Zero()));
  CHECK(r.noise_mrad < 1e-6);
  // Lengths are kept: the nose angle, its rate and the misalignment, each turned by phi.
  CHECK(std::hypot(r.theta(0), r.theta(1)) == Approx(1e3 * std::hypot(req.truth(0), req.truth(1))).epsilon(1e-6));
  CHECK(std::hypot(r.theta(2), r.theta(3)) == Approx(1e3 * std::hypot(req.truth(2), req.truth(3))).epsilon(1e-6));
  CHECK(std::hypot(r.theta(4), r.theta(5)) == Approx(1e3 * std::hypot(req.truth(4), req.truth(5))).epsilon(1e-6));
}

TEST_CASE("an EOG offset between two grid points is fitted in its own basin, not in the alias 1.5 ms on",
          "[discrepancy][grid]") {
  // GEM 7, the closed form itself, no noise: an offset of 1.1 ms lies between the grid points
  // 1.0 and 1.5 ms, and the grid's profile is 0.0163 mrad^2 at 1.0 ms, 0.0162 at 2.5 ms (the
  // basin of an alias near 2.6 ms, 0.0073 at its floor): from the best grid point alone the fit
  // stopped at 2.585 ms. Both basins are refined (docs/diagnose.md §G); the truth's is exact.
  SimRequest req;
  req.rocket = rocket_preset("gem7");
  req.truth << 0.306758409e-3, -0.106543674e-3, 472.110367e-3, -77.369386e-3, -3.054293e-3, -1.89291221e-3;
  req.dt_ms = 1.5684185;
  req.t_end_ms = 275.158963;
  for (const double offset_ms : {1.1, 1.22042, 1.7}) {
    req.hidden.eog_offset_ms = offset_ms;
    const FitSamples samples = select_samples(simulate_flight(req));
    const ExtendedModel model(req.rocket, {Effect::kEogTimeOffset});
    const ExtendedFit f = fit_extended(model, samples, model.neutral_theta(Params::Zero()));
    INFO("offset " << offset_ms << " ms, fitted " << f.value("eog_offset_ms") << " ms, rss " << f.rss);
    CHECK(f.value("eog_offset_ms") == Approx(offset_ms).margin(1e-4));
    CHECK(f.noise_mrad < 1e-4);  // the lever file's 6 decimals
  }
}

namespace {
// 80 ms of GEM 7 at 1 kHz, 0.05 mrad noise, a 2% fast clock (the look-alike cases below).
SimRequest short_gem7_clock_record() {
  SimRequest req;
  req.rocket = rocket_preset("gem7");
  req.truth = test::paper_gem8_lsq();
  req.t_end_ms = 80.0;
  req.dt_ms = 1.0;
  req.model = SimModel::kNonlinear;
  req.noise_mrad = 0.05;
  req.seed = 3;
  req.hidden.clock_scale = 0.02;
  return req;
}
}  // namespace

TEST_CASE("look-alikes: on a short GEM 7 record a clock error and a stiffness error are both named",
          "[discrepancy]") {
  // 80 ms of GEM 7 (spin 7.5 Hz): a 2% fast clock moves the spin phase by 0.012 cycle, unseen
  // in the noise, and the bending phase by 0.2 cycle, which a stiffness (1 + e)^2 times the
  // file's does as well (bending frequency ~ sqrt(k), docs/diagnose.md §L).
  const SimRequest req = short_gem7_clock_record();
  const FitSamples samples = select_samples(simulate_flight(req));
  const DiagnoseResult r = diagnose(req.rocket, samples);
  std::vector<std::vector<std::string>> explanations = r.alternatives;
  explanations.push_back(r.effects_found);
  std::sort(explanations.begin(), explanations.end());
  const std::vector<std::vector<std::string>> expected = {{"clock_scale"}, {"joint_stiffness"}};
  CHECK(explanations == expected);
  CHECK(r.verdict == Verdict::kExplained);
  const std::string text = format_diagnosis(r, "short.csv", "gem7", 0.01);
  CHECK(text.find("or equally") != std::string::npos);
  CHECK(text.find("cannot tell them apart") != std::string::npos);
  // The stiffness explanation is the clock's, translated by the physics of the shared signature.
  const ExtendedModel stiff(req.rocket, {Effect::kJointStiffness});
  const ExtendedFit f = fit_extended(stiff, samples, stiff.neutral_theta(Params::Zero()));
  INFO("stiffness factor " << f.value("stiffness_factor") << " +- " << f.sigma_of("stiffness_factor"));
  CHECK(f.value("stiffness_factor") == Approx(1.02 * 1.02).margin(0.01));
}

TEST_CASE("look-alikes whose headlines differ by many sigma: the record does not determine the mallaunch rate",
          "[discrepancy][headline]") {
  // The short GEM 7 record of the case above with twice the paper's nose rates: the clock
  // model reads the rates per true second, the stiffness model per file second, 2% apart
  // (5 mrad/s on 225), while their fits are equally good (BIC within 0.2).
  SimRequest req = short_gem7_clock_record();
  req.truth(kThetaRateN0) *= 2.0;
  req.truth(kPsiRateN0) *= 2.0;
  const DiagnoseResult r = diagnose(req.rocket, select_samples(simulate_flight(req)));
  const Headline& h = r.headline;
  REQUIRE(h.models.size() >= 2);
  const ModelHeadline* clock = nullptr;
  const ModelHeadline* stiff = nullptr;
  for (const ModelHeadline& m : h.models) {
    if (m.names == std::vector<std::string>{"clock_scale"}) clock = &m;
    if (m.names == std::vector<std::string>{"joint_stiffness"}) stiff = &m;
  }
  REQUIRE(clock != nullptr);
  REQUIRE(stiff != nullptr);
  const double gap = std::abs(clock->total.total.magnitude_mrad_s - stiff->total.total.magnitude_mrad_s);
  const double combined = std::hypot(clock->total.total.sigma_mrad_s, stiff->total.total.sigma_mrad_s);
  INFO("clock " << clock->total.total.magnitude_mrad_s << " +- " << clock->total.total.sigma_mrad_s << ", stiffness "
                << stiff->total.total.magnitude_mrad_s << " +- " << stiff->total.total.sigma_mrad_s);
  CHECK(gap > 5.0 * combined);
  // The ratio of the two is the clock's: the stiffness model reads file seconds as true ones.
  CHECK(stiff->total.total.magnitude_mrad_s / clock->total.total.magnitude_mrad_s == Approx(1.02).margin(0.01));
  CHECK_FALSE(h.determined);
  // The averaged sigma covers the spread: at least half the gap.
  CHECK(h.total_sigma_mrad_s > 0.4 * gap);
  const std::string text = format_diagnosis(r, "short.csv", "gem7", 0.01);
  CHECK(text.find("this record does not determine the mallaunch rate") != std::string::npos);
  CHECK(text.find(fmt::format("{:.1f} under clock_scale", clock->total.total.magnitude_mrad_s)) != std::string::npos);
  CHECK(text.find(fmt::format("{:.1f} under joint_stiffness", stiff->total.total.magnitude_mrad_s)) != std::string::npos);
  const auto j = diagnosis_json(r, "short.csv", "gem7", 0.01, {});
  CHECK(j["mallaunch"]["determined"] == false);
  CHECK(j["mallaunch"]["models"].size() == h.models.size());
}

TEST_CASE("nothing named: diagnose's headline is lever-fit's, to the last bit", "[discrepancy][headline]") {
  for (const char* rocket : {"gem8", "gem7"}) {
    SimRequest req;
    req.rocket = rocket_preset(rocket);
    req.rocket_ref = rocket;
    req.truth = test::paper_gem8_lsq();
    req.dt_ms = 2.0;
    req.model = SimModel::kNonlinear;
    req.noise_mrad = 0.05;
    req.seed = 17;
    const LeverRecord rec = simulate_flight(req);
    const DiagnoseResult d = diagnose_flight(rec, req.rocket);
    REQUIRE(d.effects_found.empty());
    const Report plain = fit_flight(rec, req.rocket, rocket, FlightOptions{});
    const Mallaunch& m = plain.mallaunch();
    CHECK(d.headline.models.size() == 1);
    CHECK(d.headline.total_rate_mrad_s == Approx(m.total.total.magnitude_mrad_s).epsilon(1e-9));
    CHECK(d.headline.total_sigma_mrad_s == Approx(m.total.total.sigma_mrad_s).epsilon(1e-9));
    CHECK(d.headline.rate_mrad_s == Approx(m.magnitude_mrad_s).epsilon(1e-9));
    CHECK(d.headline.determined);
  }
}

TEST_CASE("an unexplained record's headline rests on an incomplete model: its sigma knows the leftover",
          "[discrepancy][headline][slow]") {
  // A vibration of the lever's mount (outside the catalog) of 0.2 mrad on 0.05 mrad noise, a
  // random phase per record and channel: the verdict is unexplained, every model incomplete.
  // At 17 Hz the line is well apart from the model's slow motion; at 5 Hz (1.25 cycles in the
  // record) it looks like it, the selection names instrument effects that absorb it and move
  // the rate, and the white sigma covers the truth on 17 of 40 records. The coloured sigma and
  // the evidence of n / kappa samples (every subset model then counts) cover far more often.
  struct Case {
    double line_hz;
    double min_within2;      // fraction of the unexplained records within 2 sigma
    double min_gain_over_white;
  };
  for (const Case c : {Case{17.0, 0.9, 1.0}, Case{5.0, 0.7, 1.5}}) {
    std::mt19937_64 rng(2207);
    std::uniform_real_distribution<double> phase(0.0, 2.0 * std::numbers::pi);
    int records = 0, unexplained = 0, within2 = 0, within2_white = 0;
    SimRequest req;
    req.rocket = rocket_preset("gem8");
    req.truth = test::paper_gem8_lsq();
    req.model = SimModel::kNonlinear;
    const double truth = true_transverse_rate_mrad_s(req).norm();
    for (std::uint64_t seed = 501; seed < 541; ++seed) {
      const Flight f = clean_flight("gem8", seed, 2.0, false, 0.05);
      FitSamples s = simulate(f);
      const double ph = phase(rng), ph_yaw = phase(rng);
      for (ChannelSamples* ch : {&s.pitch, &s.yaw})
        for (std::size_t i = 0; i < ch->size(); ++i)
          ch->value_mrad[i] += 0.2 * std::sin(2 * std::numbers::pi * c.line_hz * ch->t_s[i] + (ch == &s.yaw ? ph_yaw : ph));
      const DiagnoseResult d = diagnose(rocket_preset("gem8"), s);
      ++records;
      if (d.verdict != Verdict::kUnexplained) continue;
      ++unexplained;
      CHECK(d.headline.incomplete_model);
      CHECK(d.headline.kappa >= 1.0);
      within2 += std::abs(d.headline.total_rate_mrad_s - truth) < 2.0 * d.headline.total_sigma_mrad_s ? 1 : 0;
      // What the final model alone would claim with its white sigma.
      const ExtendedFit& last = d.final_step().fit;
      const TransverseRate white = transverse_rate_of(ExtendedModel(rocket_preset("gem8"), last.effects), last);
      within2_white += std::abs(white.total.magnitude_mrad_s - truth) < 2.0 * white.total.sigma_mrad_s ? 1 : 0;
    }
    INFO(c.line_hz << " Hz: " << unexplained << " of " << records << " unexplained; within 2 sigma: " << within2
                   << " (final model, white sigma: " << within2_white << ")");
    CHECK(unexplained >= 35);
    CHECK(within2 >= static_cast<int>(std::ceil(c.min_within2 * unexplained)));
    CHECK(within2 >= c.min_gain_over_white * within2_white);
  }
}

TEST_CASE("a channel read inverted: channel_gain would need an implausible gain, is refused, the record unexplained",
          "[discrepancy][ranges][slow]") {
  // A wiring error outside the catalog: the pitch channel reads -1 x the nose pitch. channel_gain
  // can mimic it exactly only as (1 + g) / (1 - g) = -1, that is |g| -> infinity with the
  // response scaled to nothing (a mallaunch rate a fraction of the truth, as on the issue's
  // record); the local fit, which cannot cross g = 1 where the yaw channel vanishes, stops
  // beyond the range on the way (0.35 here): either way no instrument error of this kind.
  Flight f;
  f.rocket = "gem8";
  f.noise_mrad = 0.05;
  f.seed = 29;
  FitSamples s = simulate(f);
  for (double& v : s.pitch.value_mrad) v = -v;
  const Rocket rocket = rocket_preset("gem8");

  DiagnoseOptions only_gain;
  only_gain.candidates = {Effect::kChannelGain};
  const DiagnoseResult r1 = diagnose(rocket, s, only_gain);
  REQUIRE(r1.refusals.size() == 1);
  CHECK(r1.refusals[0].effect == Effect::kChannelGain);
  CHECK(std::abs(r1.refusals[0].value) >= 0.3);  // at or beyond the documented range
  CHECK(r1.effects_found.empty());
  CHECK(r1.verdict == Verdict::kUnexplained);

  const DiagnoseResult r2 = diagnose(rocket, s);
  CHECK_FALSE(contains(r2.effects_found, "channel_gain"));
  for (const DiagnoseStep& step : r2.steps) CHECK_FALSE(range_refusal(step.fit.params, step.fit.theta).has_value());
  for (const ModelHeadline& m : r2.headline.models) CHECK_FALSE(contains(m.names, "channel_gain"));
  const std::string text = format_diagnosis(r2, "inverted.csv", "GEM 8", 0.01);
  INFO(text);
  CHECK(r2.verdict == Verdict::kUnexplained);  // nothing in the catalog reads a channel inverted
  CHECK(text.find("refused: channel_gain would need a gain difference of") != std::string::npos);
  CHECK(text.find("explained by channel_gain") == std::string::npos);
  CHECK(text.find("mrad/s: met") == std::string::npos);
}
