// The data-quality checks (io/quality.hpp, estimation/plausibility.hpp; docs/quality.md) as
// claims: each fires on a nonlinear-simulated record with its defect put in, none fires on a
// clean record of either rocket, and where a handling is applied the headline after it lies
// within 3 sigma of the simulation's own truth.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <map>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "lever/io/quality.hpp"
#include "lever/report/flight.hpp"
#include "lever/report/quality_report.hpp"
#include "support/coverage_matrix.hpp"

using namespace lever;

namespace {

struct Sim {
  CoverageCase c;
  LeverRecord record;
  Rocket rocket;   ///< the rocket given to the fit (the spin defect changes it)
  double truth = 0.0;
};

Sim clean_sim(const std::string& rocket, std::uint64_t seed) {
  Sim s;
  s.c = make_coverage_case(kCleanKind, rocket, seed);
  s.record = coverage_record(s.c);
  s.rocket = s.c.request.rocket;
  s.truth = true_transverse_rate_mrad_s(s.c.request).norm();
  return s;
}

Channel& pick(LeverRecord& r, std::mt19937_64& rng) {
  return std::bernoulli_distribution(0.5)(rng) ? r.pitch : r.yaw;
}

std::size_t middle_index(const Channel& c, std::mt19937_64& rng) {
  const std::size_t n = c.time_ms.size();
  return std::uniform_int_distribution<std::size_t>(n / 4, n / 2)(rng);
}

void erase_at(Channel& c, std::size_t i) {
  c.time_ms.erase(c.time_ms.begin() + static_cast<std::ptrdiff_t>(i));
  c.value_mrad.erase(c.value_mrad.begin() + static_cast<std::ptrdiff_t>(i));
  c.line.erase(c.line.begin() + static_cast<std::ptrdiff_t>(i));
}

void insert_at(Channel& c, std::size_t i, double t, double v) {
  c.time_ms.insert(c.time_ms.begin() + static_cast<std::ptrdiff_t>(i), t);
  c.value_mrad.insert(c.value_mrad.begin() + static_cast<std::ptrdiff_t>(i), v);
  c.line.insert(c.line.begin() + static_cast<std::ptrdiff_t>(i), 0);
}

/// A defect: what it does to the simulated flight, the finding it must raise, whether a handling
/// applies (the headline after it is then checked against the truth).
struct Defect {
  std::string name;
  QualityKind kind;
  bool handled;
  std::function<void(Sim&, std::mt19937_64&)> apply;
};

std::vector<Defect> defects() {
  std::vector<Defect> d;
  d.push_back({"held value of 10-40 samples", QualityKind::kHeldValue, true, [](Sim& s, std::mt19937_64& rng) {
                 Channel& c = pick(s.record, rng);
                 const int len = std::uniform_int_distribution<int>(10, 40)(rng);
                 const std::size_t start = middle_index(c, rng);
                 for (std::size_t i = start + 1; i < std::min(c.time_ms.size(), start + static_cast<std::size_t>(len)); ++i)
                   c.value_mrad[i] = c.value_mrad[start];
               }});
  d.push_back({"saturation at 10-20% of the excursion", QualityKind::kSaturation, true,
               [](Sim& s, std::mt19937_64& rng) {
                 Channel& c = pick(s.record, rng);
                 const auto [lo, hi] = std::minmax_element(c.value_mrad.begin(), c.value_mrad.end());
                 const double f = std::uniform_real_distribution<double>(0.1, 0.2)(rng);
                 const bool top = std::bernoulli_distribution(0.5)(rng);
                 const double level = top ? *hi - f * (*hi - *lo) : *lo + f * (*hi - *lo);
                 for (double& v : c.value_mrad) v = top ? std::min(v, level) : std::max(v, level);
               }});
  d.push_back({"quantisation step of 0.1-0.3 mrad", QualityKind::kQuantisation, false,
               [](Sim& s, std::mt19937_64& rng) {
                 const double q = std::uniform_real_distribution<double>(0.1, 0.3)(rng);
                 for (Channel* c : {&s.record.pitch, &s.record.yaw})
                   for (double& v : c->value_mrad) v = q * std::round(v / q);
               }});
  d.push_back({"duplicated time tags", QualityKind::kDuplicateTime, true, [](Sim& s, std::mt19937_64& rng) {
                 Channel& c = pick(s.record, rng);
                 const std::size_t k = middle_index(c, rng);
                 insert_at(c, k + 1, c.time_ms[k], c.value_mrad[k]);  // a repeated frame
                 const std::size_t k2 = k + 10;
                 c.time_ms[k2 + 1] = c.time_ms[k2];  // a tag repeated with another sample's value
               }});
  d.push_back({"reversed time tags", QualityKind::kReversedTime, true, [](Sim& s, std::mt19937_64& rng) {
                 Channel& c = pick(s.record, rng);
                 const std::size_t k = middle_index(c, rng);
                 std::swap(c.time_ms[k], c.time_ms[k + 1]);
               }});
  d.push_back({"one channel inverted", QualityKind::kSignContradicted, false, [](Sim& s, std::mt19937_64& rng) {
                 for (double& v : pick(s.record, rng).value_mrad) v = -v;
               }});
  d.push_back({"a telemetry dropout of 20-40 sampling intervals", QualityKind::kGap, false,
               [](Sim& s, std::mt19937_64& rng) {
                 const double dt = s.c.request.dt_ms;
                 const double t0 = s.record.pitch.time_ms[middle_index(s.record.pitch, rng)];
                 const double t1 = t0 + dt * std::uniform_real_distribution<double>(20.0, 40.0)(rng);
                 for (Channel* c : {&s.record.pitch, &s.record.yaw})
                   for (std::size_t i = c->time_ms.size(); i-- > 0;)
                     if (c->time_ms[i] > t0 && c->time_ms[i] < t1) erase_at(*c, i);
               }});
  d.push_back({"angles in degrees under a _mrad header", QualityKind::kNoiseLevel, false, [](Sim& s, std::mt19937_64&) {
                 for (Channel* c : {&s.record.pitch, &s.record.yaw})
                   for (double& v : c->value_mrad) v *= 180.0 / std::numbers::pi / 1000.0;
               }});
  d.push_back({"the rocket's spin in Hz", QualityKind::kSpinContradicted, false, [](Sim& s, std::mt19937_64&) {
                 s.rocket.spin_rate_rad_s /= 2.0 * std::numbers::pi;
               }});
  d.push_back({"the rocket's spin off by 2x", QualityKind::kSpinContradicted, false, [](Sim& s, std::mt19937_64& rng) {
                 s.rocket.spin_rate_rad_s *= std::bernoulli_distribution(0.5)(rng) ? 2.0 : 0.5;
               }});
  return d;
}

Report fit_sim(const Sim& s) { return fit_flight(s.record, s.rocket, s.c.rocket, FlightOptions{}); }

bool has_kind(const Report& r, QualityKind kind) { return r.data_quality.has(kind); }

std::string kinds(const Report& r) {
  std::string s;
  for (const QualityFinding& f : r.data_quality.findings) s += std::string(to_string(f.kind)) + "(" + f.channel + ") ";
  return s;
}

struct DefectTally {
  int records = 0, fired = 0, handled = 0, within_3_sigma = 0, before_reported = 0;
  std::map<std::string, int> kinds;  ///< every finding raised, by kind
};

/// A held word whose value is the channel's extreme is flat at the extreme: the record cannot
/// tell it from saturation, and it is reported (and handled) as that (docs/quality.md).
bool held_at_extreme(const Defect& d, const Report& r) {
  return d.kind == QualityKind::kHeldValue && r.data_quality.has(QualityKind::kSaturation);
}

/// `per_rocket` records of each rocket with the defect, from seeds `seed0`.. .
DefectTally run_defect(const Defect& d, int per_rocket, std::uint64_t seed0) {
  DefectTally t;
  for (const std::string rocket : {"gem7", "gem8"}) {
    for (int i = 0; i < per_rocket; ++i) {
      const std::uint64_t seed = mix_seed(seed0 + static_cast<std::uint64_t>(i));
      Sim s = clean_sim(rocket, seed);
      std::mt19937_64 rng(seed ^ 0x5eed);
      d.apply(s, rng);
      const Report r = fit_sim(s);
      ++t.records;
      INFO(d.name << ", " << rocket << " seed " << seed << ": " << kinds(r));
      const bool fired = has_kind(r, d.kind) || held_at_extreme(d, r);
      CHECK(fired);
      t.fired += fired ? 1 : 0;
      for (const QualityFinding& f : r.data_quality.findings) ++t.kinds[std::string(to_string(f.kind))];
      if (r.data_quality.handled()) {
        ++t.handled;
        REQUIRE(r.data_quality.after);
        const double z = (r.data_quality.after->magnitude_mrad_s - s.truth) / r.data_quality.after->sigma_mrad_s;
        t.within_3_sigma += std::abs(z) <= 3.0 ? 1 : 0;
        t.before_reported += r.data_quality.before || !r.data_quality.before_note.empty() ? 1 : 0;
      }
    }
  }
  return t;
}

void check_defects(int per_rocket) {
  std::uint64_t seed0 = 1000;
  for (const Defect& d : defects()) {
    const DefectTally t = run_defect(d, per_rocket, seed0);
    seed0 += 1000;
    INFO(d.name << ": fired on " << t.fired << "/" << t.records << ", handled " << t.handled << ", within 3 sigma "
                << t.within_3_sigma << ", before reported " << t.before_reported);
    CHECK(t.fired == t.records);
    // A handling may also apply to a defect that has none of its own (a coarse grid's pile at an
    // extreme): wherever one applies, the headline after it must cover the truth.
    if (d.handled) CHECK(t.handled == t.records);
    CHECK(t.before_reported == t.handled);
    CHECK(t.within_3_sigma >= 0.95 * t.handled);
    std::string kinds;
    for (const auto& [kind, n] : t.kinds) kinds += kind + " " + std::to_string(n) + ", ";
    WARN(d.name << ": fired " << t.fired << "/" << t.records << ", within 3 sigma after the handling "
                << t.within_3_sigma << "/" << t.handled << "; findings: " << kinds);
  }
}

int clean_false_alarms(int per_rocket, std::map<std::string, int>& by_kind) {
  int alarms = 0;
  for (const std::string rocket : {"gem7", "gem8"}) {
    for (int i = 0; i < per_rocket; ++i) {
      const std::uint64_t seed = mix_seed(77 + static_cast<std::uint64_t>(i));
      const Sim s = clean_sim(rocket, seed);
      const Report r = fit_sim(s);
      INFO(rocket << " seed " << seed << ": " << kinds(r));
      CHECK(r.data_quality.findings.empty());
      alarms += r.data_quality.findings.empty() ? 0 : 1;
      for (const QualityFinding& f : r.data_quality.findings) ++by_kind[std::string(to_string(f.kind))];
    }
  }
  return alarms;
}

}  // namespace

TEST_CASE("a held value, a clipped extreme and repeated or reversed time tags are found and left out",
          "[quality]") {
  LeverRecord r;
  r.source = "unit.csv";
  for (int i = 0; i < 60; ++i) {
    r.pitch.time_ms.push_back(i);
    r.pitch.value_mrad.push_back(3.0 * std::sin(0.3 * i) + 0.001 * std::cos(7.7 * i * i));
    r.pitch.line.push_back(i + 2);
  }
  r.yaw = r.pitch;
  SECTION("a held run keeps its first sample") {
    for (int i = 21; i < 35; ++i) r.yaw.value_mrad[static_cast<std::size_t>(i)] = r.yaw.value_mrad[20];
    const RecordQuality q = check_record(r);
    REQUIRE(q.findings.size() == 1);
    CHECK(q.findings[0].kind == QualityKind::kHeldValue);
    CHECK(q.findings[0].channel == "yaw");
    CHECK(q.findings[0].t_ms == 20.0);
    CHECK(q.findings[0].n == 15);
    CHECK(q.excluded == 14);
    CHECK(q.handled.yaw.time_ms.size() == 46);
    CHECK(q.handled.pitch.time_ms.size() == 60);
  }
  SECTION("a clipped top leaves out every sample on it") {
    const double level = 2.4;
    int clipped = 0;
    for (double& v : r.pitch.value_mrad)
      if (v > level) {
        v = level;
        ++clipped;
      }
    const RecordQuality q = check_record(r);
    REQUIRE(q.findings.size() == 1);
    CHECK(q.findings[0].kind == QualityKind::kSaturation);
    CHECK(q.findings[0].n == clipped);
    CHECK(q.excluded == clipped);
  }
  SECTION("a repeated frame drops the repeat; a conflicting or reversed tag drops the pair") {
    insert_at(r.pitch, 11, r.pitch.time_ms[10], r.pitch.value_mrad[10]);
    r.pitch.time_ms[31] = r.pitch.time_ms[30];
    std::swap(r.yaw.time_ms[40], r.yaw.time_ms[41]);
    const RecordQuality q = check_record(r);
    REQUIRE(q.findings.size() == 2);
    CHECK(q.findings[0].kind == QualityKind::kDuplicateTime);
    CHECK(q.findings[0].n == 2);
    CHECK(q.findings[0].excluded == 3);
    CHECK(q.findings[1].kind == QualityKind::kReversedTime);
    CHECK(q.findings[1].excluded == 2);
    CHECK(times_increasing(q.handled));
    CHECK(q.handled.pitch.time_ms.size() == 61 - 3);
  }
  SECTION("a clean record raises nothing and is taken as is") {
    const RecordQuality q = check_record(r);
    CHECK(q.findings.empty());
    CHECK(q.excluded == 0);
  }
}

TEST_CASE("an unexplained verdict names the finding that may account for it", "[quality]") {
  DataQuality q;
  QualityFinding f;
  f.kind = QualityKind::kHeldValue;
  f.channel = "yaw";
  f.t_ms = 162.0;
  f.n = 25;
  f.detail = "the channel holds one value (0.1234 mrad) for 25 samples from 162.000 to 186.000 ms: a held telemetry word";
  q.findings.push_back(f);
  const std::string unexplained = data_quality_clause(q, true);
  CHECK(unexplained.find("unexplained by the catalog") != std::string::npos);
  CHECK(unexplained.find("the yaw channel: the channel holds one value") != std::string::npos);
  q.excluded = 24;
  CHECK(data_quality_clause(q, false) == " (after the data-quality handling: 24 samples excluded)");
  CHECK(data_quality_clause(DataQuality{}, true).empty());
}

TEST_CASE("the noise-level criterion brackets an optical lever's noise", "[quality]") {
  CHECK_FALSE(check_noise_level("pitch", 0.05, 100, 0.0).has_value());
  const auto degrees = check_noise_level("yaw", 0.05 * 180.0 / std::numbers::pi / 1000.0, 100, 0.0);
  REQUIRE(degrees);
  CHECK(degrees->detail.find("degrees") != std::string::npos);
  CHECK(check_noise_level("yaw", 50.0, 100, 0.0).has_value());
}

TEST_CASE("each check fires on its defect in simulated flights of both rockets (a few records)", "[quality]") {
  check_defects(2);
}

TEST_CASE("no check fires on clean simulated flights of both rockets (a few records)", "[quality]") {
  std::map<std::string, int> by_kind;
  CHECK(clean_false_alarms(5, by_kind) == 0);
}

TEST_CASE("each check fires on every defective record and none on 200 clean ones and the handled headlines cover the truth",
          "[quality][slow]") {
  check_defects(20);
  std::map<std::string, int> by_kind;
  const int alarms = clean_false_alarms(100, by_kind);
  for (const auto& [kind, n] : by_kind) WARN(kind << ": " << n << " false alarms in 200 clean records");
  CHECK(alarms == 0);
}
