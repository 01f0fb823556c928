// The inputs of a least-squares fit (docs/fitting.md): parameter units, the --loss and --fix
// texts, the samples of a record's fit window and the identifiability rule applied before any
// solve; the solve itself is in fit.cpp.
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/quote.hpp"
#include "lever/estimation/fit.hpp"

namespace lever {

namespace {
constexpr double kMilli = 1000.0;  // rad -> mrad, rad/s -> mrad/s (same factor for all six)
}  // namespace

const std::array<std::string, kNumParams>& param_units() {
  static const std::array<std::string, kNumParams> units = {"mrad",   "mrad", "mrad/s",
                                                            "mrad/s", "mrad", "mrad"};
  return units;
}

int param_index(std::string_view name) {
  const auto& names = param_names();
  for (int j = 0; j < kNumParams; ++j) {
    if (names[static_cast<std::size_t>(j)] == name) return j;
  }
  return -1;
}

Params to_display(const Params& si) { return si * kMilli; }
Params to_si(const Params& display) { return display / kMilli; }

std::string LossSpec::str() const {
  switch (kind) {
    case LossKind::kHuber: return fmt::format("huber:{}", scale_mrad);
    case LossKind::kCauchy: return fmt::format("cauchy:{}", scale_mrad);
    case LossKind::kSquared: break;
  }
  return "none";
}

namespace {
double parse_double(std::string_view text, const std::string& what) {
  const std::string s(text);
  // As strtod reads a number: leading blanks and a '+' are allowed.
  std::string_view digits(s);
  while (!digits.empty() && std::isspace(static_cast<unsigned char>(digits.front()))) digits.remove_prefix(1);
  if (digits.size() > 1 && digits.front() == '+' && digits[1] != '-') digits.remove_prefix(1);
  double v = 0.0;
  const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), v);
  if (digits.empty() || ec != std::errc() || end != digits.data() + digits.size())
    throw std::invalid_argument(fmt::format("{}: {} is not a number", what, quote_input(s)));
  if (!std::isfinite(v)) throw std::invalid_argument(fmt::format("{}: {} is not finite", what, quote_input(s)));
  return v;
}
}  // namespace

LossSpec parse_loss(std::string_view text) {
  if (text == "none" || text == "squared" || text == "l2") return {};
  const auto colon = text.find(':');
  const std::string_view kind = text.substr(0, colon);
  LossSpec spec;
  if (kind == "huber") {
    spec.kind = LossKind::kHuber;
  } else if (kind == "cauchy") {
    spec.kind = LossKind::kCauchy;
  } else {
    throw std::invalid_argument(
        fmt::format("unknown loss {} (use huber:S, cauchy:S with S in mrad, or none)", quote_input(text)));
  }
  if (colon == std::string_view::npos) {
    throw std::invalid_argument(fmt::format("loss {} needs a scale in mrad, e.g. {}:0.3", quote_input(text), kind));
  }
  spec.scale_mrad = parse_double(text.substr(colon + 1), "loss scale");
  if (!(spec.scale_mrad > 0.0)) {
    throw std::invalid_argument(fmt::format("loss scale must be > 0 mrad (got {})", quote_input(text.substr(colon + 1))));
  }
  return spec;
}

std::pair<int, double> parse_fix(std::string_view text) {
  const auto eq = text.find('=');
  if (eq == std::string_view::npos) {
    throw std::invalid_argument(fmt::format("{} is not NAME=VALUE (names: {})", quote_input(text),
                                            fmt::join(param_names(), ", ")));
  }
  const std::string_view name = text.substr(0, eq);
  const int j = param_index(name);
  if (j < 0) {
    throw std::invalid_argument(fmt::format("unknown parameter {} (names: {})", quote_input(name),
                                            fmt::join(param_names(), ", ")));
  }
  const double value = parse_double(text.substr(eq + 1), std::string(name));
  return {j, value};
}

std::string_view to_string(NoiseSource source) {
  switch (source) {
    case NoiseSource::kGiven: return "given";
    case NoiseSource::kEstimated: return "estimated";
    case NoiseSource::kPooled: return "pooled";
    case NoiseSource::kNone: break;
  }
  return "none";
}

namespace {
void add_channel(const Channel& in, double t_eog_ms, std::optional<double> t_max_ms, ChannelSamples& out) {
  for (std::size_t i = 0; i < in.time_ms.size(); ++i) {
    const double rel_ms = in.time_ms[i] - t_eog_ms;
    if (t_max_ms && rel_ms > *t_max_ms) continue;
    out.t_s.push_back(rel_ms / 1000.0);
    out.time_ms.push_back(in.time_ms[i]);
    out.value_mrad.push_back(in.value_mrad[i]);
    out.line.push_back(i < in.line.size() ? in.line[i] : 0);
  }
}

void add_synthetic(const std::vector<double>& t_ms, const std::vector<double>& v, ChannelSamples& out) {
  if (t_ms.size() != v.size()) throw std::invalid_argument("make_samples: times and values differ in length");
  for (std::size_t i = 0; i < t_ms.size(); ++i) {
    out.t_s.push_back(t_ms[i] / 1000.0);
    out.time_ms.push_back(t_ms[i]);
    out.value_mrad.push_back(v[i]);
    out.line.push_back(0);
  }
}
}  // namespace

FitSamples select_samples(const LeverRecord& record, std::optional<double> t_max_ms) {
  FitSamples s;
  s.t_eog_ms = record.t_eog_ms;
  add_channel(record.pitch, record.t_eog_ms, t_max_ms, s.pitch);
  add_channel(record.yaw, record.t_eog_ms, t_max_ms, s.yaw);
  return s;
}

FitSamples make_samples(const std::vector<double>& pitch_time_ms, const std::vector<double>& pitch_mrad,
                        const std::vector<double>& yaw_time_ms, const std::vector<double>& yaw_mrad) {
  FitSamples s;
  add_synthetic(pitch_time_ms, pitch_mrad, s.pitch);
  add_synthetic(yaw_time_ms, yaw_mrad, s.yaw);
  return s;
}

namespace {
/// "7 pitch samples", "22 pitch and 25 yaw samples".
std::string describe_samples(const FitSamples& s) {
  if (s.yaw.size() == 0) return fmt::format("{} pitch samples", s.pitch.size());
  if (s.pitch.size() == 0) return fmt::format("{} yaw samples", s.yaw.size());
  return fmt::format("{} pitch and {} yaw samples", s.pitch.size(), s.yaw.size());
}

/// Time from the first to the last sample of either channel, ms.
double record_span_ms(const FitSamples& s) {
  double first = std::numeric_limits<double>::infinity(), last = -first;
  for (const ChannelSamples* c : {&s.pitch, &s.yaw}) {
    if (c->size() == 0) continue;
    first = std::min(first, c->time_ms.front());
    last = std::max(last, c->time_ms.back());
  }
  return last > first ? last - first : 0.0;
}

/// Longest period of the bending modes seen from the ground, ms (0 when there is none).
double bending_period_ms(const TwoBodyModel& model) {
  double period_ms = 0.0;
  for (const Mode& m : model.modes()) {
    if (m.kind == "bending" && m.inertial_frequency_hz > 0.0) period_ms = std::max(period_ms, 1000.0 / m.inertial_frequency_hz);
  }
  return period_ms;
}
}  // namespace

void check_sampling(const TwoBodyModel& model, const FitSamples& samples, const FitOptions& options) {
  const int N = static_cast<int>(samples.size());
  int nf = 0;
  for (const auto& f : options.fixed) nf += f ? 0 : 1;
  if (N == 0) throw FitError("not identifiable: there are no samples in the fit window");
  if (N < nf) throw FitError(fmt::format("not identifiable: {} samples for {} free parameters", N, nf));
  const IdentifiabilityLimits& lim = options.limits;
  const double span_ms = record_span_ms(samples);
  const std::string what = fmt::format("{} over {:.3g} ms cannot determine {} parameters", describe_samples(samples),
                                       span_ms, nf);
  if (lim.require_bending_period && nf == kNumParams) {
    const double bending_ms = bending_period_ms(model);
    if (span_ms < bending_ms) {
      throw FitError(fmt::format("{}: the record is shorter than one bending period ({:.3g} ms)", what, bending_ms));
    }
    const double spin_ms = 2000.0 * std::numbers::pi / std::abs(model.rocket().spin_rate_rad_s);
    if ((samples.pitch.size() == 0 || samples.yaw.size() == 0) && span_ms < spin_ms) {
      throw FitError(fmt::format("{}: a single channel must span one spin period ({:.3g} ms) to separate the modes "
                                 "(the spin turns the bending plane through the missing channel)",
                                 what, spin_ms));
    }
  }
  const bool estimated = (samples.pitch.size() > 0 && !options.pitch_noise_mrad) ||
                         (samples.yaw.size() > 0 && !options.yaw_noise_mrad);
  if (estimated && N - nf < lim.min_residual_dof) {
    throw FitError(fmt::format("{} samples for {} free parameters leave {} residual degrees of freedom, fewer than "
                               "the {} a noise estimate needs (give the noise of each channel)",
                               N, nf, N - nf, lim.min_residual_dof));
  }
}

}  // namespace lever
