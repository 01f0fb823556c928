#pragma once
// The coverage matrix of issue 22: does the reported mallaunch rate lie within its own sigma
// of the truth? One definition shared by the acceptance cases (tests/test_coverage.cpp) and
// the tool that prints the table (tests/bench/coverage_matrix.cpp).
//
// Records come from the nonlinear two-body simulation with random flight conditions and, per
// case, one catalog effect of a random size between its detection limit for that record's
// sampling and noise and 10 times that limit. The truth is the simulation's own transverse
// angular momentum about the mass centre at true EOG over I_T (true_transverse_rate_mrad_s);
// z = (reported - truth) / sigma on the magnitude. What "reported" is lives in the two
// adapters reported_by_diagnose and reported_by_fit, and nowhere else.
//
// Every record is a pure function of (kind, rocket, seed): a record seen in the table is
// regenerated alone by make_coverage_case with the seed printed next to it, and the matrix
// is the same whichever subset of effects or number of threads is run.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <exception>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Core>

#include "lever/estimation/detection.hpp"
#include "lever/estimation/discrepancy.hpp"
#include "lever/model/effects.hpp"
#include "lever/report/flight.hpp"
#include "lever/sim/simulate.hpp"

namespace lever {
namespace {  // each including program gets its own copy (one test or tool per binary); inline: a
             // program may use only part of it

/// The two record kinds without a hidden effect (names that are not catalog effects).
inline const std::string kCleanKind = "clean";
inline const std::string kHighRateKind = "clean-highrate";

/// A rate as a front end reports it: the total transverse rate at EOG (vector, magnitude)
/// and the 1-sigma of the magnitude, mrad/s.
struct Reported {
  Eigen::Vector2d rate = Eigen::Vector2d::Zero();
  double magnitude = std::numeric_limits<double>::quiet_NaN();
  double sigma = std::numeric_limits<double>::quiet_NaN();
};

/// What `lever-fit diagnose` reports as the total transverse rate at EOG: the headline, every
/// source of momentum, averaged over the credible models (headline.hpp).
inline Reported reported_by_diagnose(const DiagnoseResult& d) {
  Reported r;
  r.rate = d.headline.total.rate_mrad_s;
  r.magnitude = d.headline.total_rate_mrad_s;
  r.sigma = d.headline.total_sigma_mrad_s;
  return r;
}

/// What plain `lever-fit` reports as the total transverse rate at EOG.
inline Reported reported_by_fit(const Report& report) {
  const RateVector& t = report.mallaunch().total.total;
  Reported r;
  r.rate = t.rate_mrad_s;
  r.magnitude = t.magnitude_mrad_s;
  r.sigma = t.sigma_mrad_s;
  return r;
}

/// One record of the matrix, before it is simulated.
struct CoverageCase {
  std::string kind;    ///< a catalog effect's name, kCleanKind or kHighRateKind
  std::string rocket;  ///< "gem7" or "gem8"
  std::uint64_t seed = 0;
  SimRequest request;  ///< SimModel::kNonlinear, the hidden effect in request.hidden
  bool jitter = false; ///< irregular sampling: a random ~70% of each channel's samples kept
  /// The effect's size: |deviation from neutral| in the detection limit's parameter and unit
  /// (for outliers: their size in noise sigmas); NaN for the clean kinds.
  double magnitude = std::numeric_limits<double>::quiet_NaN();
  double limit = std::numeric_limits<double>::quiet_NaN();  ///< detection limit, same unit
  bool capped = false;  ///< 10 x limit is above coverage_ceiling: the size was drawn below it
  int redraws = 0;      ///< flight conditions drawn again because the limit was above the ceiling
  std::string unit;
};

/// One record's outcome.
struct CoverageOutcome {
  CoverageCase c;
  Eigen::Vector2d truth_rate = Eigen::Vector2d::Zero();
  double truth = std::numeric_limits<double>::quiet_NaN();  ///< |truth_rate|
  Reported diagnose, fit;
  double z_diagnose = std::numeric_limits<double>::quiet_NaN();
  double z_fit = std::numeric_limits<double>::quiet_NaN();
  std::vector<std::string> effects_found;
  std::string verdict;
  int credible_models = 0;  ///< diagnose's credible set (headline.hpp)
  int unseen_readings = 0;  ///< covered readings of effects the selection did not name (CoverReason::kUnseen)
  bool determined = true;   ///< diagnose: the credible models agree within their sigmas
  std::string diagnose_error, fit_error;  ///< the exception's message when one threw
  double diagnose_seconds = 0.0;  ///< wall time of diagnose_flight on this record (not in any table)
};

// The record's keep masks for irregular sampling, by file-sample index (so that the same file
// instants are kept whatever the hidden effect does to the record's start).
struct KeepMasks {
  std::vector<bool> pitch, yaw;
};

inline KeepMasks keep_masks(std::uint64_t seed, std::size_t count) {
  std::mt19937_64 rng(seed * 7919 + 17);
  std::bernoulli_distribution keep(0.7);
  KeepMasks m;
  for (std::size_t i = 0; i < count; ++i) {
    m.pitch.push_back(keep(rng));
    m.yaw.push_back(keep(rng));
  }
  return m;
}

inline std::size_t sample_count(const SimRequest& r) {
  return static_cast<std::size_t>(std::floor(r.t_end_ms / r.dt_ms + 1e-9)) + 1;  // as simulate_flight
}

inline std::size_t sample_index(double t_ms, double dt_ms) { return static_cast<std::size_t>(std::lround(t_ms / dt_ms)); }

/// The record as the lever writes it (simulate_flight), thinned when the case has jitter.
inline LeverRecord coverage_record(const CoverageCase& c) {
  LeverRecord rec = simulate_flight(c.request);
  if (!c.jitter) return rec;
  const KeepMasks masks = keep_masks(c.seed, sample_count(c.request));
  for (auto [ch, mask] : {std::pair{&rec.pitch, &masks.pitch}, std::pair{&rec.yaw, &masks.yaw}}) {
    Channel out;
    for (std::size_t i = 0; i < ch->time_ms.size(); ++i) {
      const std::size_t k = sample_index(ch->time_ms[i], c.request.dt_ms);
      if (k < mask->size() && !(*mask)[k]) continue;
      out.time_ms.push_back(ch->time_ms[i]);
      out.value_mrad.push_back(ch->value_mrad[i]);
      out.line.push_back(0);
    }
    *ch = out;
  }
  return rec;
}

/// The record's nominal sampling (every file instant, thinned by the jitter masks), values zero:
/// what the detection limit is computed for before the effect's size is chosen.
inline FitSamples nominal_sampling(const CoverageCase& c) {
  const std::size_t n = sample_count(c.request);
  const KeepMasks masks = keep_masks(c.seed, n);
  std::vector<double> tp, ty;
  for (std::size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) * c.request.dt_ms;
    if (!c.jitter || masks.pitch[i]) tp.push_back(t);
    if (!c.jitter || masks.yaw[i]) ty.push_back(t);
  }
  return make_samples(tp, std::vector<double>(tp.size(), 0.0), ty, std::vector<double>(ty.size(), 0.0));
}

/// Deterministic, well-mixed seed of a record from the matrix seed and its place (splitmix64).
inline std::uint64_t mix_seed(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

/// The largest size of an effect the matrix puts in a record, in the detection limit's unit:
/// the edge of the range diagnose searches (docs/diagnose.md §G: spin acceleration +-300 rad/s^2,
/// stiffness factor 0.6-1.7, damping factor up to 30, EOG offset +-10 ms, clock scale +-5%), and
/// for the rest a size no instrument or rocket of this kind plausibly has (and the simulation
/// takes: a channel gain must stay positive, a skew below 1000 mrad): channel gain difference
/// 0.2, axis skew 200 mrad, dynamic imbalance 50 mrad. Some detection limits exceed 1/10 of it
/// (axis skew 20-350 mrad, channel gain 0.01-0.15, GEM 7's imbalance 10-25 mrad).
inline double coverage_ceiling(Effect e) {
  switch (e) {
    case Effect::kSpinRateDrift: return 300.0;
    case Effect::kJointStiffness: return 0.6;
    case Effect::kJointDamping: return 29.0;
    case Effect::kEogTimeOffset: return 10.0;
    case Effect::kClockScale: return 0.05;
    case Effect::kChannelGain: return 0.2;
    case Effect::kAxisSkew: return 200.0;
    case Effect::kChannelDelay: return 4.0;
    case Effect::kDynamicImbalance: return 50.0;
    default: return std::numeric_limits<double>::infinity();
  }
}

/// The edges of issue 28's extended matrix: kinds beyond one effect at 1-10x its limit.
///  - imbalance-edge[-halfspin]: dynamic imbalance log-uniform from its detection limit to 50
///    mrad, at the rocket's spin or at half of it (a rocket file with half the spin rate; the
///    imbalance's forcing goes as the spin squared, so its limit is higher there);
///  - imbalance+launcher-adding / -cancelling: the same imbalance at the rocket's spin or half
///    of it (drawn), with a launcher rate of 0.3-1x the imbalance's own momentum along it or
///    against it (the truth's two momentum sources then add or nearly cancel);
///  - lookalike-EFFECT: one member of a look-alike pair of docs/diagnose.md §L (sensor_bias,
///    dynamic_imbalance, launcher_rate, eog_time_offset) at 1-3x its detection limit, where the
///    selection is most likely to take its partner;
///  - trap-EFFECT: the unbounded-parameter traps, an instrument defect of the kind of EFFECT
///    (channel_gain, eog_time_offset) 1.5-3x beyond the upper end of its physical range
///    (docs/diagnose.md "Physical ranges"), so that the best fit of that effect needs an
///    implausible value: a channel reading 2.6-19x the other, an EOG 22-45 ms before t = 0.
inline const std::vector<std::string>& edge_kinds() {
  static const std::vector<std::string> k = {"imbalance-edge",
                                             "imbalance-edge-halfspin",
                                             "imbalance+launcher-adding",
                                             "imbalance+launcher-cancelling",
                                             "lookalike-sensor_bias",
                                             "lookalike-dynamic_imbalance",
                                             "lookalike-launcher_rate",
                                             "lookalike-eog_time_offset",
                                             "trap-channel_gain",
                                             "trap-eog_time_offset"};
  return k;
}

/// What an edge kind puts in its record: the catalog effect sized from its limit, the range of
/// the size (as factors of the limit, the upper end capped at coverage_ceiling), the spin.
struct EdgeKind {
  Effect effect = Effect::kDynamicImbalance;
  double lo = 1.0, hi = 10.0;  ///< size from lo x limit to hi x limit (log-uniform)
  bool to_ceiling = false;     ///< hi is the ceiling itself
  int spin = 0;                ///< 0: the rocket's, 1: half of it, 2: drawn between the two
  int launcher = 0;            ///< +1 adding, -1 cancelling, 0 none
  bool beyond_range = false;   ///< lo, hi are factors of the range's upper end, not of the limit
};

inline std::optional<EdgeKind> edge_kind(const std::string& kind) {
  EdgeKind e;
  if (kind == "imbalance-edge" || kind == "imbalance-edge-halfspin") {
    e.to_ceiling = true;
    e.spin = kind == "imbalance-edge" ? 0 : 1;
    return e;
  }
  if (kind == "imbalance+launcher-adding" || kind == "imbalance+launcher-cancelling") {
    e.to_ceiling = true;
    e.spin = 2;
    e.launcher = kind == "imbalance+launcher-adding" ? 1 : -1;
    return e;
  }
  const std::string trap = "trap-";
  if (kind.rfind(trap, 0) == 0) {
    const std::optional<Effect> f = effect_from_name(kind.substr(trap.size()));
    if (!f || (*f != Effect::kChannelGain && *f != Effect::kEogTimeOffset)) return std::nullopt;
    e.effect = *f;
    e.beyond_range = true;
    e.lo = 1.5;
    e.hi = 3.0;
    return e;
  }
  const std::string prefix = "lookalike-";
  if (kind.rfind(prefix, 0) == 0) {
    const std::optional<Effect> f = effect_from_name(kind.substr(prefix.size()));
    if (!f) return std::nullopt;
    e.effect = *f;
    e.hi = 3.0;
    return e;
  }
  return std::nullopt;
}

/// Regenerate one record from its kind, rocket and seed (the seed printed in the table).
/// Random flight conditions: EOG nose angles uniform in +-1 mrad, nose rates of 50-500 mrad/s
/// in a random direction, misalignment 0-5 mrad in a random direction, sampling 1-2.5 ms
/// (a third of the records irregular), 200-300 ms long, noise 0.02-0.1 mrad; the high-rate
/// clean records 1-5 kHz over 500 ms with 0.05 mrad. The effect's size is log-uniform from
/// its detection limit (detection.hpp, for this record's sampling and noise, against the base
/// model at the true parameters) to 10 times it (at most coverage_ceiling), in a random
/// direction or sign (a factor below 1 only where it stays above the search range's floor).
/// Where the limit itself is above the ceiling, the flight conditions are drawn again.
inline CoverageCase make_coverage_case(const std::string& kind, const std::string& rocket, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  auto uniform = [&](double a, double b) { return a + (b - a) * unit(rng); };
  auto direction = [&] {
    const double phi = uniform(-std::numbers::pi, std::numbers::pi);
    return Eigen::Vector2d(std::cos(phi), std::sin(phi));
  };
  auto sign = [&] { return unit(rng) < 0.5 ? -1.0 : 1.0; };

  CoverageCase c;
  c.kind = kind;
  c.rocket = rocket;
  c.seed = seed;
  SimRequest& req = c.request;
  req.rocket = rocket_preset(rocket);
  req.rocket_ref = rocket;
  req.flight = kind + "-" + std::to_string(seed);
  req.model = SimModel::kNonlinear;
  req.seed = seed;
  const std::optional<EdgeKind> edge = edge_kind(kind);
  const std::optional<Effect> effect = edge ? std::optional<Effect>(edge->effect) : effect_from_name(kind);
  if (!effect && kind != kCleanKind && kind != kHighRateKind)
    throw std::invalid_argument("coverage matrix: no such kind " + kind);
  const bool half_spin = edge && (edge->spin == 1 || (edge->spin == 2 && unit(rng) < 0.5));
  if (half_spin) req.rocket.spin_rate_rad_s *= 0.5;
  // Flight conditions, drawn again (at most 20 times) while the effect's detection limit is
  // above its ceiling: there it cannot be put in at a detectable size.
  for (;; ++c.redraws) {
    const Eigen::Vector2d angles(uniform(-1.0, 1.0), uniform(-1.0, 1.0));  // mrad
    const Eigen::Vector2d rates = uniform(50.0, 500.0) * direction();      // mrad/s
    const Eigen::Vector2d alpha = uniform(0.0, 5.0) * direction();         // mrad
    req.truth << angles.x() * 1e-3, angles.y() * 1e-3, rates.x() * 1e-3, rates.y() * 1e-3, alpha.x() * 1e-3,
        alpha.y() * 1e-3;
    if (kind == kHighRateKind) {
      req.dt_ms = 1000.0 / uniform(1000.0, 5000.0);
      req.t_end_ms = 500.0;
      req.noise_mrad = 0.05;
      c.jitter = false;
    } else {
      req.dt_ms = uniform(1.0, 2.5);
      req.t_end_ms = uniform(200.0, 300.0);
      req.noise_mrad = uniform(0.02, 0.1);
      c.jitter = unit(rng) < 1.0 / 3.0 && kind != "outliers";  // outliers: none thinned away
    }
    if (!effect || *effect == Effect::kOutliers) break;
    const ExtendedModel base(req.rocket, {});
    const DetectionContext context{{}, base.neutral_theta(req.truth)};
    const std::vector<DetectionLimit> lim =
        detection_limits(req.rocket, nominal_sampling(c), context, req.noise_mrad, {*effect}, {});
    c.limit = lim.at(0).value;
    c.unit = lim.at(0).unit;
    if (std::isfinite(c.limit) && c.limit > 0.0 && c.limit <= coverage_ceiling(*effect)) break;
    if (c.redraws == 19)
      throw std::runtime_error("coverage matrix: no detectable size of " + kind + " in 20 draws for " + req.flight);
  }
  if (!effect) return c;

  HiddenEffects& h = req.hidden;
  if (*effect == Effect::kOutliers) {
    c.magnitude = uniform(10.0, 30.0);
    c.unit = "sigma";
    h.outlier_count = 1 + static_cast<int>(unit(rng) * 4.0);  // 1-4
    h.outlier_mrad = c.magnitude * req.noise_mrad;
    return c;
  }
  // Log-uniform over [limit, 10 limit], within what the tool searches and the simulation
  // takes (coverage_ceiling): capped sizes are drawn from [limit, cap].
  const double cap = coverage_ceiling(*effect);
  const double lo = edge ? edge->lo : 1.0, hi = edge ? (edge->to_ceiling ? cap / c.limit : edge->hi) : 10.0;
  double m = c.limit * lo * std::pow(std::min(hi * c.limit, cap) / (lo * c.limit), unit(rng));
  if (edge && edge->beyond_range) {
    const double upper = effect_info(*effect).params.at(0).upper;
    m = upper * lo * std::pow(hi / lo, unit(rng));
  }
  c.magnitude = m;
  c.capped = !(edge && edge->beyond_range) && hi * c.limit > cap;
  switch (*effect) {
    case Effect::kSensorBias: h.sensor_bias_mrad = m * direction(); break;
    case Effect::kSpinRateDrift: h.spin_accel_rad_s2 = sign() * m; break;
    case Effect::kJointStiffness: h.stiffness_factor = 1.0 + (m < 0.4 ? sign() : 1.0) * m; break;
    case Effect::kJointDamping: h.damping_factor = 1.0 + (m < 0.5 ? sign() : 1.0) * m; break;
    case Effect::kLauncherRate: h.launcher_rate_mrad_s = m * direction(); break;
    case Effect::kDynamicImbalance:
      h.imbalance_rad = m * 1e-3;
      h.imbalance_phase_rad = uniform(-std::numbers::pi, std::numbers::pi);
      break;
    case Effect::kAeroMoment: h.aero_k = sign() * m; break;
    case Effect::kEogTimeOffset: h.eog_offset_ms = sign() * m; break;
    case Effect::kClockScale: h.clock_scale = sign() * m; break;
    case Effect::kChannelGain: {
      // Symmetric, so that the common gain (not identifiable, docs/diagnose.md §10) is 1; a
      // trap's |g| of 0.45-0.9 is one channel reading (1 + g) / (1 - g) = 2.6-19x the other.
      const double g = sign() * m;
      h.channel_gain = Eigen::Vector2d(1.0 + g, 1.0 - g);
      break;
    }
    case Effect::kAxisSkew: h.axis_skew_mrad = sign() * m; break;
    case Effect::kChannelDelay: h.catalog.set("channel_delay_ms", sign() * m); break;
    case Effect::kOutliers: break;
  }
  if (edge && edge->launcher != 0) {
    // The imbalance's own momentum at EOG (the truth with it less the truth without it), and a
    // launcher rate of 0.3-1 times it along it (adding) or against it (cancelling).
    SimRequest without = req;
    without.hidden.imbalance_rad = 0.0;
    const Eigen::Vector2d own = true_transverse_rate_mrad_s(req) - true_transverse_rate_mrad_s(without);
    h.launcher_rate_mrad_s = edge->launcher * uniform(0.3, 1.0) * own;
  }
  return c;
}

/// Which records the matrix holds: every effect x both rockets x `per_cell`, `clean` clean
/// records and `high_rate` long high-rate clean ones (each split between the rockets). The
/// defaults are the acceptance case's (tests/test_coverage.cpp). The issue asks for at least
/// 20 per effect x rocket; at 40 records a group a calibrated sigma would still miss one of
/// the thresholds (2 sigma >= 90%, 3 sigma >= 97%, 1 sigma in 50-85%) with probability ~5%,
/// and with 14 groups some group would fail half the time. At 120 a group (60 per effect x
/// rocket) it is 0.4% a group, 5% for the 14; about 200 s of CPU here.
struct CoverageConfig {
  int per_cell = 60;
  int clean = 200;
  int high_rate = 80;
  std::uint64_t seed = 22;
  std::vector<std::string> kinds;  ///< empty: every catalog effect and both clean kinds
};

struct CaseSpec {
  std::string kind, rocket;
  std::uint64_t seed = 0;
};

inline std::vector<std::string> all_kinds() {
  std::vector<std::string> k;
  for (const EffectInfo& e : effect_catalog()) k.push_back(e.name);
  k.push_back(kCleanKind);
  k.push_back(kHighRateKind);
  return k;
}

/// Every kind the tools know: the acceptance matrix's and the edges.
inline std::vector<std::string> known_kinds() {
  std::vector<std::string> k = all_kinds();
  k.insert(k.end(), edge_kinds().begin(), edge_kinds().end());
  return k;
}

/// The records of the matrix, in print order: kinds in catalog order then clean, high-rate;
/// within a kind gem7 then gem8 (alternating for the clean kinds' total).
inline std::vector<CaseSpec> coverage_specs(const CoverageConfig& cfg) {
  const std::vector<std::string> every = known_kinds();
  const std::size_t acceptance = all_kinds().size();  // the edges only when asked for by name
  std::vector<CaseSpec> v;
  for (std::size_t k = 0; k < every.size(); ++k) {
    const std::string& kind = every[k];
    if (cfg.kinds.empty() ? k >= acceptance : std::find(cfg.kinds.begin(), cfg.kinds.end(), kind) == cfg.kinds.end())
      continue;
    const int total = kind == kCleanKind ? cfg.clean : kind == kHighRateKind ? cfg.high_rate : 2 * cfg.per_cell;
    for (int r = 0; r < 2; ++r) {
      const std::string rocket = r == 0 ? "gem7" : "gem8";
      const int count = total / 2 + (r == 0 ? total % 2 : 0);
      for (int i = 0; i < count; ++i) {
        // The seed depends on the record's place only (kind, rocket, index), never on which
        // other kinds are run.
        const std::uint64_t place = (static_cast<std::uint64_t>(k) << 40) ^ (static_cast<std::uint64_t>(r) << 32) ^
                                    static_cast<std::uint64_t>(i);
        v.push_back({kind, rocket, mix_seed(cfg.seed ^ mix_seed(place)) % 1000000000000ULL});
      }
    }
  }
  return v;
}

inline double z_of(const Reported& r, double truth) { return (r.magnitude - truth) / r.sigma; }

/// Simulate one record, take the truth, run diagnose and the plain fit on it.
inline CoverageOutcome run_coverage_case(const CaseSpec& spec) {
  CoverageOutcome o;
  o.c = make_coverage_case(spec.kind, spec.rocket, spec.seed);
  const LeverRecord record = coverage_record(o.c);
  o.truth_rate = true_transverse_rate_mrad_s(o.c.request);
  o.truth = o.truth_rate.norm();
  const Rocket& rocket = o.c.request.rocket;
  try {
    const auto t0 = std::chrono::steady_clock::now();
    const DiagnoseResult d = diagnose_flight(record, rocket);
    o.diagnose_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    o.diagnose = reported_by_diagnose(d);
    o.z_diagnose = z_of(o.diagnose, o.truth);
    o.effects_found = d.effects_found;
    o.verdict = verdict_name(d.verdict);
    o.credible_models = static_cast<int>(d.headline.models.size());
    o.unseen_readings = static_cast<int>(std::count_if(d.headline.covered.begin(), d.headline.covered.end(), [](const ModelHeadline& m) {
      return m.cover_reason == CoverReason::kUnseen;
    }));
    o.determined = d.headline.determined;
  } catch (const std::exception& e) {
    o.diagnose_error = e.what();
  }
  try {
    o.fit = reported_by_fit(fit_flight(record, rocket, o.c.rocket, FlightOptions{}));
    o.z_fit = z_of(o.fit, o.truth);
  } catch (const std::exception& e) {
    o.fit_error = e.what();
  }
  return o;
}

/// Every record of `specs` on `jobs` threads; the outcomes in the order of specs.
inline std::vector<CoverageOutcome> run_coverage(const std::vector<CaseSpec>& specs, int jobs) {
  std::vector<CoverageOutcome> out(specs.size());
  std::vector<std::exception_ptr> errors(specs.size());
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    for (std::size_t i; (i = next.fetch_add(1)) < specs.size();) {
      try {
        out[i] = run_coverage_case(specs[i]);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  for (int j = 1; j < std::max(1, jobs); ++j) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);  // the first failed record in order
  return out;
}

/// Coverage of one group of records. A record whose front end threw counts as outside every
/// interval (it reported no rate); NaN z likewise.
struct CoverageStats {
  int n = 0;
  int within1 = 0, within2 = 0, within3 = 0;
  int failed = 0;  ///< threw or gave no finite z
  double median_abs_z = std::numeric_limits<double>::quiet_NaN();
  double worst_z = std::numeric_limits<double>::quiet_NaN();  ///< largest |z|, with its sign
  std::uint64_t worst_seed = 0;
  double frac1() const { return n ? static_cast<double>(within1) / n : 0.0; }
  double frac2() const { return n ? static_cast<double>(within2) / n : 0.0; }
  double frac3() const { return n ? static_cast<double>(within3) / n : 0.0; }
};

template <class Pred>
CoverageStats coverage_stats(const std::vector<CoverageOutcome>& outcomes, Pred select, bool plain_fit) {
  CoverageStats s;
  std::vector<double> abs_z;
  for (const CoverageOutcome& o : outcomes) {
    if (!select(o)) continue;
    ++s.n;
    const double z = plain_fit ? o.z_fit : o.z_diagnose;
    if (!std::isfinite(z)) {
      ++s.failed;
      abs_z.push_back(std::numeric_limits<double>::infinity());
      if (!std::isinf(s.worst_z)) {  // the first record that gave no rate
        s.worst_z = std::numeric_limits<double>::infinity();
        s.worst_seed = o.c.seed;
      }
      continue;
    }
    const double a = std::abs(z);
    abs_z.push_back(a);
    s.within1 += a <= 1.0;
    s.within2 += a <= 2.0;
    s.within3 += a <= 3.0;
    if (std::isnan(s.worst_z) || (std::isfinite(s.worst_z) && a > std::abs(s.worst_z))) {
      s.worst_z = z;
      s.worst_seed = o.c.seed;
    }
  }
  if (!abs_z.empty()) {
    std::sort(abs_z.begin(), abs_z.end());
    const std::size_t m = abs_z.size();
    s.median_abs_z = m % 2 ? abs_z[m / 2] : 0.5 * (abs_z[m / 2 - 1] + abs_z[m / 2]);
  }
  return s;
}

}  // namespace
}  // namespace lever
