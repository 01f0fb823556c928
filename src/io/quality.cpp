// Data-quality checks of a lever record (quality.hpp); rules and thresholds: docs/quality.md.
#include "lever/io/quality.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <tuple>
#include <utility>

#include <fmt/format.h>

namespace lever {

std::string_view to_string(QualityKind kind) {
  switch (kind) {
    case QualityKind::kDuplicateTime: return "duplicate_time";
    case QualityKind::kReversedTime: return "reversed_time";
    case QualityKind::kGap: return "gap";
    case QualityKind::kHeldValue: return "held_value";
    case QualityKind::kSaturation: return "saturation";
    case QualityKind::kQuantisation: return "quantisation";
    case QualityKind::kNoiseLevel: return "noise_level";
    case QualityKind::kSignContradicted: return "sign_contradicted";
    case QualityKind::kSpinContradicted: return "spin_contradicted";
  }
  return "unknown";
}

std::string QualityFinding::effect() const {
  if (excluded == 0) return "kept and flagged";
  return fmt::format("{} sample{} excluded from the fit", excluded, excluded == 1 ? "" : "s");
}

std::string quality_warning(const QualityFinding& f) {
  return fmt::format("data quality: {} {}: {} ({})", f.channel, to_string(f.kind), f.detail, f.effect());
}

namespace {

/// (count) x p^(k-1): the chance of a run of k events of per-step probability p anywhere among
/// `count` places, the one statistic of the held, saturation and gap checks.
double chance_of_run(double count, double p, int k) { return count * std::pow(std::clamp(p, 0.0, 1.0), k - 1); }

struct ChannelQuality {
  std::vector<QualityFinding> findings;
  std::vector<bool> exclude;  // by file index
};

/// Time order: the file-order samples as an increasing sequence of kept indices. A repeated
/// sample (same time, same value) drops the repeat; a duplicated time tag with another value or
/// a tag before its predecessor's leaves out both samples of the pair (which one carries the
/// wrong tag is unknown).
std::vector<std::size_t> order_times(const Channel& c, const std::string& name, ChannelQuality& q) {
  std::vector<std::size_t> kept;
  int repeated = 0, conflicting = 0, reversed = 0;
  double t_dup = 0.0, t_rev = 0.0;
  int line_dup = 0, line_rev = 0;
  const auto line_of = [&](std::size_t i) { return i < c.line.size() ? c.line[i] : 0; };
  for (std::size_t i = 0; i < c.time_ms.size(); ++i) {
    if (kept.empty() || c.time_ms[i] > c.time_ms[kept.back()]) {
      kept.push_back(i);
      continue;
    }
    const std::size_t last = kept.back();
    q.exclude[i] = true;
    if (c.time_ms[i] == c.time_ms[last]) {
      if (repeated + conflicting == 0) {
        t_dup = c.time_ms[i];
        line_dup = line_of(i);
      }
      if (c.value_mrad[i] == c.value_mrad[last]) {
        ++repeated;
        continue;
      }
      ++conflicting;
    } else {
      if (reversed == 0) {
        t_rev = c.time_ms[i];
        line_rev = line_of(i);
      }
      ++reversed;
    }
    q.exclude[last] = true;
    kept.pop_back();
  }
  if (repeated + conflicting > 0) {
    QualityFinding f;
    f.kind = QualityKind::kDuplicateTime;
    f.channel = name;
    f.t_ms = t_dup;
    f.n = repeated + conflicting;
    f.excluded = repeated + 2 * conflicting;
    f.detail = fmt::format(
        "{} time tag{} the previous sample's (first at {:.3f} ms{}): {} repeated sample{} (same value, the repeat "
        "dropped), {} with another value (both left out: which tag is wrong is unknown)",
        f.n, f.n == 1 ? " repeats" : "s repeat", t_dup, line_dup > 0 ? fmt::format(", line {}", line_dup) : "",
        repeated, repeated == 1 ? "" : "s", conflicting);
    q.findings.push_back(std::move(f));
  }
  if (reversed > 0) {
    QualityFinding f;
    f.kind = QualityKind::kReversedTime;
    f.channel = name;
    f.t_ms = t_rev;
    f.n = reversed;
    f.excluded = 2 * reversed;
    f.detail = fmt::format(
        "{} time tag{} before the previous sample's (first at {:.3f} ms{}): swapped or corrupted tags, both samples "
        "of each pair left out",
        reversed, reversed == 1 ? " is" : "s are", t_rev, line_rev > 0 ? fmt::format(", line {}", line_rev) : "");
    q.findings.push_back(std::move(f));
  }
  return kept;
}

void check_gaps(const Channel& c, const std::vector<std::size_t>& idx, const std::string& name,
                const QualityLimits& limits, ChannelQuality& q) {
  if (idx.size() < 4) return;
  std::vector<double> d;
  for (std::size_t j = 0; j + 1 < idx.size(); ++j) d.push_back(c.time_ms[idx[j + 1]] - c.time_ms[idx[j]]);
  std::vector<double> sorted = d;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
  const double median = sorted[sorted.size() / 2];
  if (!(median > 0.0)) return;
  // The channel's own rate of a missing sample: intervals beyond 1.5 medians (the gap itself counts,
  // which keeps the rate above zero on regular sampling).
  const double missing = static_cast<double>(std::count_if(d.begin(), d.end(), [&](double x) { return x > 1.5 * median; }));
  const double p = missing / static_cast<double>(d.size());
  for (std::size_t j = 0; j < d.size(); ++j) {
    const double intervals = d[j] / median;
    if (intervals < limits.min_gap_intervals) continue;
    const int k = static_cast<int>(std::lround(intervals));
    if (chance_of_run(static_cast<double>(d.size()), p, k) >= limits.false_alarm) continue;
    QualityFinding f;
    f.kind = QualityKind::kGap;
    f.channel = name;
    f.t_ms = c.time_ms[idx[j]];
    f.n = k - 1;
    f.detail = fmt::format(
        "no sample for {:.3f} ms after {:.3f} ms ({:.1f} times the channel's median interval of {:.3f} ms): a telemetry "
        "dropout, the fit has no information there",
        d[j], f.t_ms, intervals, median);
    q.findings.push_back(std::move(f));
  }
}

/// Maximal runs of identical consecutive values on the ordered samples: (first position, length).
std::vector<std::pair<std::size_t, int>> equal_runs(const Channel& c, const std::vector<std::size_t>& idx) {
  std::vector<std::pair<std::size_t, int>> runs;
  std::size_t j = 0;
  while (j < idx.size()) {
    std::size_t e = j + 1;
    while (e < idx.size() && c.value_mrad[idx[e]] == c.value_mrad[idx[j]]) ++e;
    if (e - j >= 2) runs.emplace_back(j, static_cast<int>(e - j));
    j = e;
  }
  return runs;
}

void check_saturation_and_held(const Channel& c, const std::vector<std::size_t>& idx, const std::string& name,
                               const QualityLimits& limits, ChannelQuality& q) {
  const std::size_t n = idx.size();
  if (n < 4) return;
  double lo = c.value_mrad[idx[0]], hi = lo;
  for (std::size_t i : idx) {
    lo = std::min(lo, c.value_mrad[i]);
    hi = std::max(hi, c.value_mrad[i]);
  }
  if (!(hi > lo)) return;  // a constant channel: nothing is measured, the fit says so
  const auto runs = equal_runs(c, idx);
  // The channel's chance rate of two equal consecutive values, the extremes' and the tested run's own
  // pairs left out (+1: a record with no repeat at all still has a finite rate).
  double equal_pairs = 0.0, extreme_pairs = 0.0;
  for (const auto& [start, len] : runs) {
    equal_pairs += len - 1;
    const double v = c.value_mrad[idx[start]];
    if (v == hi || v == lo) extreme_pairs += len - 1;
  }
  const double pairs = static_cast<double>(n - 1);
  // Saturation: samples piled on an extreme value, in one run or several.
  std::vector<double> saturated;
  for (const double level : {hi, lo}) {
    std::vector<std::size_t> at;
    for (std::size_t j = 0; j < n; ++j)
      if (c.value_mrad[idx[j]] == level) at.push_back(j);
    const int k = static_cast<int>(at.size());
    if (k < limits.min_saturated) continue;
    const double p = (equal_pairs - extreme_pairs + 1.0) / pairs;
    if (chance_of_run(static_cast<double>(n), p, k) >= limits.false_alarm) continue;
    QualityFinding f;
    f.kind = QualityKind::kSaturation;
    f.channel = name;
    f.t_ms = c.time_ms[idx[at.front()]];
    f.n = k;
    f.excluded = k;
    for (std::size_t j : at) q.exclude[idx[j]] = true;
    saturated.push_back(level);
    f.detail = fmt::format(
        "{} samples sit on the channel's {} value {:.4f} mrad (first at {:.3f} ms): the sensor or its telemetry "
        "saturates there, the true angle lay beyond",
        k, level == hi ? "largest" : "smallest", level, f.t_ms);
    q.findings.push_back(std::move(f));
  }
  // Held values: a run elsewhere longer than the channel's repeat rate allows.
  for (const auto& [start, len] : runs) {
    const double v = c.value_mrad[idx[start]];
    if (len < limits.min_held_run || std::find(saturated.begin(), saturated.end(), v) != saturated.end()) continue;
    const double p = (equal_pairs - (len - 1) + 1.0) / pairs;
    if (chance_of_run(pairs, p, len) >= limits.false_alarm) continue;
    QualityFinding f;
    f.kind = QualityKind::kHeldValue;
    f.channel = name;
    f.t_ms = c.time_ms[idx[start]];
    f.n = len;
    f.excluded = len - 1;
    for (int r = 1; r < len; ++r) q.exclude[idx[start + static_cast<std::size_t>(r)]] = true;
    f.detail = fmt::format(
        "the channel holds one value ({:.4f} mrad) for {} samples from {:.3f} to {:.3f} ms: a held telemetry word, "
        "only its first sample is a measurement",
        v, len, f.t_ms, c.time_ms[idx[start + static_cast<std::size_t>(len) - 1]]);
    q.findings.push_back(std::move(f));
  }
}

void check_quantisation(const Channel& c, const std::vector<std::size_t>& idx, const std::string& name,
                        const QualityLimits& limits, ChannelQuality& q) {
  if (static_cast<int>(idx.size()) < limits.min_quantised_samples) return;
  std::vector<double> u;
  u.reserve(idx.size());
  for (std::size_t i : idx) u.push_back(c.value_mrad[i]);
  std::sort(u.begin(), u.end());
  u.erase(std::unique(u.begin(), u.end()), u.end());
  if (u.size() < 3) return;
  double step = u[1] - u[0];
  for (std::size_t j = 1; j + 1 < u.size(); ++j) step = std::min(step, u[j + 1] - u[j]);
  if (!(step >= limits.min_quantum_mrad)) return;
  // Every value on the grid u0 + k step, to a thousandth of the step (far below a printed
  // decimal's rounding for steps of a few urad and more).
  for (const double v : u) {
    const double r = (v - u[0]) / step;
    if (std::abs(r - std::round(r)) > 1e-3) return;
  }
  QualityFinding f;
  f.kind = QualityKind::kQuantisation;
  f.channel = name;
  f.t_ms = c.time_ms[idx.front()];
  f.n = static_cast<int>(idx.size());
  f.detail = fmt::format(
      "every value lies on a grid of {:.4g} mrad ({} levels): quantisation adds {:.3g} mrad rms (step / sqrt 12) to "
      "the noise, which the estimated noise includes",
      step, u.size(), step / std::sqrt(12.0));
  q.findings.push_back(std::move(f));
}

ChannelQuality check_channel(const Channel& c, const std::string& name, const QualityLimits& limits) {
  ChannelQuality q;
  q.exclude.assign(c.time_ms.size(), false);
  const std::vector<std::size_t> ordered = order_times(c, name, q);
  check_gaps(c, ordered, name, limits, q);
  check_saturation_and_held(c, ordered, name, limits, q);
  check_quantisation(c, ordered, name, limits, q);
  return q;
}

Channel kept_samples(const Channel& c, const std::vector<bool>& exclude) {
  Channel out;
  for (std::size_t i = 0; i < c.time_ms.size(); ++i) {
    if (exclude[i]) continue;
    out.time_ms.push_back(c.time_ms[i]);
    out.value_mrad.push_back(c.value_mrad[i]);
    out.line.push_back(i < c.line.size() ? c.line[i] : 0);
  }
  return out;
}

}  // namespace

RecordQuality check_record(const LeverRecord& record, const QualityLimits& limits) {
  RecordQuality r;
  r.handled = record;
  for (auto [channel, name, out] : {std::tuple{&record.pitch, "pitch", &r.handled.pitch},
                                    std::tuple{&record.yaw, "yaw", &r.handled.yaw}}) {
    ChannelQuality q = check_channel(*channel, name, limits);
    for (auto& f : q.findings) {
      r.excluded += f.excluded;
      r.findings.push_back(std::move(f));
    }
    *out = kept_samples(*channel, q.exclude);
  }
  return r;
}

bool times_increasing(const LeverRecord& record) {
  for (const Channel* c : {&record.pitch, &record.yaw}) {
    for (std::size_t i = 1; i < c->time_ms.size(); ++i)
      if (!(c->time_ms[i] > c->time_ms[i - 1])) return false;
  }
  return true;
}

std::optional<QualityFinding> check_noise_level(std::string_view channel, double noise_mrad, int n, double t_ms,
                                                const QualityLimits& limits) {
  if (!std::isfinite(noise_mrad) || n <= 0) return std::nullopt;
  QualityFinding f;
  f.kind = QualityKind::kNoiseLevel;
  f.channel = std::string(channel);
  f.t_ms = t_ms;
  f.n = n;
  if (noise_mrad < limits.noise_floor_mrad) {
    f.detail = fmt::format(
        "the noise, {:.3g} mrad, is {:.0f} times below any optical lever's ({} mrad): angles in degrees (x 17.45) or "
        "radians (x 1000) under a _mrad header? Every angle and rate would then be that factor too small",
        noise_mrad, limits.noise_floor_mrad / std::max(noise_mrad, 1e-300), limits.noise_floor_mrad);
    return f;
  }
  if (noise_mrad > limits.noise_ceiling_mrad) {
    f.detail = fmt::format(
        "the noise, {:.3g} mrad, is {:.0f} times above any optical lever's ({} mrad): angles in urad under a _mrad "
        "header, or a channel that is not a lever angle?",
        noise_mrad, noise_mrad / limits.noise_ceiling_mrad, limits.noise_ceiling_mrad);
    return f;
  }
  return std::nullopt;
}

}  // namespace lever
