// The discrepancy workflow; statistics and selection rules in docs/diagnose.md.
#include "lever/estimation/discrepancy.hpp"
#include "lever/estimation/headline.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>
#include <memory>
#include <optional>

#include <ceres/ceres.h>
#include <Eigen/Dense>
#include <fmt/format.h>

#include <boost/math/distributions/normal.hpp>

#include "lever/errors.hpp"
#include "lever/estimation/stats.hpp"
#include "lever/io/rocket_file.hpp"

namespace lever {

namespace rt = residual_tests;

namespace {

struct ModelFrequency {
  std::string name;
  double hz;
};

std::vector<ModelFrequency> model_frequencies(const Rocket& rocket) {
  const TwoBodyModel& model = *shared_two_body_model(rocket);
  const double spin_hz = std::abs(rocket.spin_rate_rad_s) / (2 * std::numbers::pi);
  std::vector<ModelFrequency> base = {{"spin", spin_hz}};
  int bending = 0;
  for (const Mode& m : model.modes()) {
    if (m.kind == "precession") {
      base.push_back({"precession (ground)", m.inertial_frequency_hz});
    } else {
      ++bending;
      base.push_back({fmt::format("bending {} (ground)", bending), m.inertial_frequency_hz});
      base.push_back({fmt::format("bending {} (body axes)", bending), m.body_frequency_hz});
    }
  }
  std::vector<ModelFrequency> all = base;
  all.push_back({"2 x spin", 2 * spin_hz});
  for (const ModelFrequency& f : base) {
    if (f.name == "spin") continue;
    all.push_back({f.name + " + spin", f.hz + spin_hz});
    if (f.hz > spin_hz) all.push_back({f.name + " - spin", f.hz - spin_hz});
    else all.push_back({"spin - " + f.name, spin_hz - f.hz});
  }
  return all;
}

}  // namespace

/// The most lags of ResidualDiagnostics' autocorrelations.
constexpr int kAcfLags = 50;

ResidualDiagnostics diagnose_residuals(const Rocket& rocket, const FitSamples& samples, const ExtendedFit& fit,
                                       double noise_mrad) {
  ResidualDiagnostics out;
  out.noise_mrad = noise_mrad > 0 ? noise_mrad : fit.noise_mrad;
  const double limit = 3.0 * out.noise_mrad;
  auto scan = [&](const std::string& channel, const ChannelSamples& ch, const std::vector<double>& res) {
    ResidualDiagnostics::Window w;
    bool open = false;
    for (std::size_t i = 0; i < res.size(); ++i) {
      const bool outside = std::abs(res[i]) > limit;
      if (outside && !open) {
        w = {channel, ch.time_ms[i], ch.time_ms[i], 0, 0.0};
        open = true;
      }
      if (outside) {
        w.t_end_ms = ch.time_ms[i];
        w.samples += 1;
        w.max_abs_mrad = std::max(w.max_abs_mrad, std::abs(res[i]));
      }
      if (!outside && open) {
        out.windows.push_back(w);
        open = false;
      }
    }
    if (open) out.windows.push_back(w);
  };
  scan("pitch", samples.pitch, fit.pitch_residual_mrad);
  scan("yaw", samples.yaw, fit.yaw_residual_mrad);

  ljung_box_both(fit.pitch_residual_mrad, fit.yaw_residual_mrad, &out.ljung_box);
  std::vector<double> both = fit.pitch_residual_mrad;
  both.insert(both.end(), fit.yaw_residual_mrad.begin(), fit.yaw_residual_mrad.end());
  out.runs = rt::runs_test(both);
  out.trend_pitch = rt::trend_test(samples.pitch.t_s, fit.pitch_residual_mrad);
  out.trend_yaw = rt::trend_test(samples.yaw.t_s, fit.yaw_residual_mrad);

  const std::vector<ModelFrequency> freqs = model_frequencies(rocket);
  auto lines = [&](const std::string& channel, const ChannelSamples& ch, const std::vector<double>& res) {
    if (ch.t_s.size() < 8) return;
    const double T = ch.t_s.back() - ch.t_s.front();
    double min_dt = std::numeric_limits<double>::infinity();
    for (std::size_t i = 1; i < ch.t_s.size(); ++i) min_dt = std::min(min_dt, ch.t_s[i] - ch.t_s[i - 1]);
    const double f_max = std::min(400.0, 0.5 / min_dt);
    for (const rt::Peak& pk : rt::periodogram_peaks(ch.t_s, res, 1.0 / T, f_max, 3, 2.0 / T)) {
      ResidualDiagnostics::Line line{channel, pk.frequency_hz, pk.power, pk.false_alarm, "unrelated to the model"};
      double best = 1.5 / T;  // within the periodogram's resolution
      for (const ModelFrequency& f : freqs) {
        if (std::abs(f.hz - pk.frequency_hz) < best) {
          best = std::abs(f.hz - pk.frequency_hz);
          line.relation = fmt::format("{} ({:.2f} Hz)", f.name, f.hz);
        }
      }
      out.lines.push_back(line);
    }
  };
  lines("pitch", samples.pitch, fit.pitch_residual_mrad);
  lines("yaw", samples.yaw, fit.yaw_residual_mrad);
  // The Ljung-Box test's lags, at most kAcfLags: a 100,000-sample record would otherwise carry
  // 25,000 lags per channel into the JSON, where a reader and the figure look at the first few.
  auto acf_of = [](const std::vector<double>& r) {
    return stats::autocorrelation_band(r, std::min(stats::ljung_box_lags(r.size()), kAcfLags));
  };
  out.acf_pitch = acf_of(fit.pitch_residual_mrad);
  out.acf_yaw = acf_of(fit.yaw_residual_mrad);
  return out;
}

namespace {

// The noise sigma that a few gross samples cannot inflate (docs/diagnose.md §12): 1.4826 x the
// upper median of |r| over both channels. Not stats::mad_sigma (the mean of the two middle
// values): the outlier limits and the residual checks' levels were set with this estimator, and
// the lower median names outliers on 1 of ~100 clean records more (tests/test_discrepancy.cpp,
// "clean records: at most 2% ...").
double robust_sigma(const ExtendedFit& fit) {
  std::vector<double> a;
  for (double r : fit.pitch_residual_mrad) a.push_back(std::abs(r));
  for (double r : fit.yaw_residual_mrad) a.push_back(std::abs(r));
  if (a.empty()) return 0.0;
  const auto mid = a.begin() + static_cast<std::ptrdiff_t>(a.size() / 2);
  std::nth_element(a.begin(), mid, a.end());
  return 1.4826 * *mid;
}

// The two-sided normal limit that n samples exceed with probability `level` together.
double outlier_limit_sigma(double level, std::size_t n) {
  const double per_sample = std::clamp(level / static_cast<double>(std::max<std::size_t>(n, 1)), 1e-300, 0.5);
  return boost::math::quantile(boost::math::complement(boost::math::normal(), 0.5 * per_sample));
}

// P(max of n |z| >= z_max) for independent standard normal samples.
double extreme_p_value(double z_max, std::size_t n) {
  const double p1 = 2.0 * boost::math::cdf(boost::math::complement(boost::math::normal(), z_max));
  return std::clamp(-std::expm1(static_cast<double>(n) * std::log1p(-std::min(p1, 1.0 - 1e-16))), 0.0, 1.0);
}

struct ScaledResidual {
  const char* channel;
  std::size_t index;
  double z;
};

std::vector<ScaledResidual> beyond(const ExtendedFit& fit, double sigma, double limit) {
  std::vector<ScaledResidual> out;
  auto scan = [&](const char* channel, const std::vector<double>& r) {
    for (std::size_t i = 0; i < r.size(); ++i)
      if (std::abs(r[i]) > limit * sigma) out.push_back({channel, i, std::abs(r[i]) / sigma});
  };
  scan("pitch", fit.pitch_residual_mrad);
  scan("yaw", fit.yaw_residual_mrad);
  return out;
}

OutlierSample describe(const FitSamples& samples, const ExtendedFit& fit, const ScaledResidual& s) {
  const bool pitch = std::string(s.channel) == "pitch";
  const ChannelSamples& ch = pitch ? samples.pitch : samples.yaw;
  const std::vector<double>& r = pitch ? fit.pitch_residual_mrad : fit.yaw_residual_mrad;
  return {s.channel, ch.time_ms[s.index], r[s.index], s.z};
}

}  // namespace

std::vector<OutlierSample> find_outliers(const FitSamples& samples, const ExtendedFit& fit, double level,
                                         double noise_mrad) {
  const double sigma = noise_mrad > 0 ? noise_mrad : robust_sigma(fit);
  std::vector<OutlierSample> out;
  if (!(sigma > 0)) return out;
  const std::size_t n = samples.size();
  const std::vector<ScaledResidual> far = beyond(fit, sigma, outlier_limit_sigma(level, n));
  // A defect is a few isolated samples; a run of large residuals is a signal (§12).
  const std::size_t at_most = std::max<std::size_t>(5, n / 20);
  if (far.empty() || far.size() > at_most) return out;
  for (const ScaledResidual& s : far) {
    const std::vector<double>& r = std::string(s.channel) == "pitch" ? fit.pitch_residual_mrad : fit.yaw_residual_mrad;
    const bool left_quiet = s.index == 0 || std::abs(r[s.index - 1]) < 3.0 * sigma;
    const bool right_quiet = s.index + 1 >= r.size() || std::abs(r[s.index + 1]) < 3.0 * sigma;
    if (!left_quiet || !right_quiet) return {};
  }
  for (const ScaledResidual& s : far) out.push_back(describe(samples, fit, s));
  return out;
}

std::vector<ResidualCheck> residual_checks(const FitSamples& samples, const ExtendedFit& fit,
                                           const ResidualDiagnostics& d, const DiagnoseOptions& options) {
  std::vector<ResidualCheck> checks;
  checks.push_back({"whiteness", d.ljung_box.p_value, false});
  checks.push_back({"runs", d.runs.p_value, false});
  // Two channels, two chances: the smaller p-value doubled (Bonferroni within the check).
  checks.push_back({"trend", std::min(1.0, 2.0 * std::min(d.trend_pitch.p_value, d.trend_yaw.p_value)), false});
  double line_fap = 1.0;
  for (const auto& l : d.lines) line_fap = std::min(line_fap, l.false_alarm);
  checks.push_back({"lines", std::min(1.0, 2.0 * line_fap), false});
  const double sigma = options.noise_mrad > 0 ? options.noise_mrad : robust_sigma(fit);
  double z_max = 0.0;
  for (double r : fit.pitch_residual_mrad) z_max = std::max(z_max, std::abs(r));
  for (double r : fit.yaw_residual_mrad) z_max = std::max(z_max, std::abs(r));
  checks.push_back({"outliers", sigma > 0 ? extreme_p_value(z_max / sigma, samples.size()) : 1.0, false});
  if (options.noise_mrad > 0) {
    const double q = fit.rss / (options.noise_mrad * options.noise_mrad);
    checks.push_back({"noise", stats::chi2_sf(q, fit.n - fit.p), false});
  }
  const double each = options.verdict_significance / static_cast<double>(checks.size());
  for (ResidualCheck& c : checks) c.rejected = c.p_value < each;
  return checks;
}

namespace {

// Least-squares amplitude of a sinusoid at f_hz (with a mean) in x(t).
double sinusoid_amplitude(const std::vector<double>& t_s, const std::vector<double>& x, double f_hz) {
  const auto n = static_cast<Eigen::Index>(t_s.size());
  Eigen::MatrixXd A(n, 3);
  Eigen::VectorXd b(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double w = 2.0 * std::numbers::pi * f_hz * t_s[static_cast<std::size_t>(i)];
    A(i, 0) = std::cos(w);
    A(i, 1) = std::sin(w);
    A(i, 2) = 1.0;
    b(i) = x[static_cast<std::size_t>(i)];
  }
  const Eigen::VectorXd c = A.colPivHouseholderQr().solve(b);
  return std::hypot(c(0), c(1));
}


// §V: what the final model leaves, where, and what outside the catalog could leave it.
Unexplained describe_leftover(const FitSamples& samples, const ExtendedFit& fit, const ResidualDiagnostics& d,
                              const std::vector<ResidualCheck>& checks, const DiagnoseOptions& options) {
  Unexplained u;
  const double each = options.verdict_significance / static_cast<double>(checks.size());
  for (const ResidualCheck& c : checks)
    if (c.rejected) u.failed_checks.push_back(c.name);
  const double T = std::max(samples.pitch.t_s.empty() ? 0.0 : samples.pitch.t_s.back() - samples.pitch.t_s.front(),
                            samples.yaw.t_s.empty() ? 0.0 : samples.yaw.t_s.back() - samples.yaw.t_s.front());
  for (const auto& l : d.lines) {
    if (!(2.0 * l.false_alarm < each)) continue;
    const double amp = sinusoid_amplitude(l.channel == "pitch" ? samples.pitch.t_s : samples.yaw.t_s,
                                          l.channel == "pitch" ? fit.pitch_residual_mrad : fit.yaw_residual_mrad,
                                          l.frequency_hz);
    auto same = std::find_if(u.lines.begin(), u.lines.end(), [&](const LeftoverLine& x) {
      return T > 0 && std::abs(x.frequency_hz - l.frequency_hz) < 1.5 / T;
    });
    if (same != u.lines.end()) {
      if (std::find(same->channels.begin(), same->channels.end(), l.channel) == same->channels.end())
        same->channels.push_back(l.channel);
      same->amplitude_mrad = std::max(same->amplitude_mrad, amp);
      same->false_alarm = std::min(same->false_alarm, 2.0 * l.false_alarm);
      continue;
    }
    const bool related = l.relation != "unrelated to the model";
    u.lines.push_back({l.frequency_hz, {l.channel}, amp, std::min(1.0, 2.0 * l.false_alarm), related, l.relation});
  }
  const double sigma = options.noise_mrad > 0 ? options.noise_mrad : robust_sigma(fit);
  if (sigma > 0)
    for (const ScaledResidual& s : beyond(fit, sigma, outlier_limit_sigma(each, samples.size())))
      u.outliers.push_back(describe(samples, fit, s));
  if (2.0 * d.trend_pitch.p_value < each) u.trends.push_back({"pitch", 0.0, d.trend_pitch.p_value});
  if (2.0 * d.trend_yaw.p_value < each) u.trends.push_back({"yaw", 0.0, d.trend_yaw.p_value});
  for (LeftoverTrend& t : u.trends) {
    const bool pitch = t.channel == "pitch";
    t.slope_mrad_s = stats::least_squares_slope(pitch ? samples.pitch.t_s : samples.yaw.t_s,
                                         pitch ? fit.pitch_residual_mrad : fit.yaw_residual_mrad);
  }
  u.windows = d.windows;

  // Plausible causes outside the catalog, from the shape of what is left (docs §V).
  const bool unrelated_line = std::any_of(u.lines.begin(), u.lines.end(), [](const auto& l) { return !l.model_frequency; });
  const bool model_line = std::any_of(u.lines.begin(), u.lines.end(), [](const auto& l) { return l.model_frequency; });
  auto failed = [&](const char* name) {
    return std::find(u.failed_checks.begin(), u.failed_checks.end(), name) != u.failed_checks.end();
  };
  if (unrelated_line)
    u.causes.push_back("a line unrelated to every model frequency: vibration of the lever or its mount, an electrical "
                       "pickup, or a higher bending mode that the two-body model does not have");
  if (model_line)
    u.causes.push_back("a line at a model frequency is left: an effect outside the located ranges (docs §G), two "
                       "effects where one was named, or wrong inertia or geometry in the rocket file");
  if (!u.outliers.empty())
    u.causes.push_back("isolated samples far outside the scatter: outliers (bad reads, dropouts); refit with "
                       "`lever-fit fit --loss huber:S` or remove them");
  if (!u.trends.empty())
    u.causes.push_back("a slow trend: a sensor drift that is not constant, or a slowly changing force (thrust, "
                       "aerodynamics) outside the catalog");
  if ((failed("whiteness") || failed("runs")) && u.lines.empty() && u.trends.empty())
    u.causes.push_back("correlated residuals without one line: colored noise of the lever, or a slowly varying "
                       "effect outside the catalog");
  if (failed("noise"))
    u.causes.push_back("residuals larger than the stated noise: the noise figure is optimistic, or an effect at the "
                       "noise level is missing");
  return u;
}

// The samples without the named outliers (matched by channel and file time).
FitSamples without(const FitSamples& samples, const std::vector<OutlierSample>& outliers) {
  FitSamples out;
  out.t_eog_ms = samples.t_eog_ms;
  auto copy = [&](const char* name, const ChannelSamples& in, ChannelSamples& dst) {
    for (std::size_t i = 0; i < in.size(); ++i) {
      const bool drop = std::any_of(outliers.begin(), outliers.end(), [&](const OutlierSample& o) {
        return o.channel == name && o.time_ms == in.time_ms[i];
      });
      if (drop) continue;
      dst.t_s.push_back(in.t_s[i]);
      dst.time_ms.push_back(in.time_ms[i]);
      dst.value_mrad.push_back(in.value_mrad[i]);
      dst.line.push_back(i < in.line.size() ? in.line[i] : 0);
    }
  };
  copy("pitch", samples.pitch, out.pitch);
  copy("yaw", samples.yaw, out.yaw);
  return out;
}

// §12: name isolated outliers of `now`, leave them out and refit the same model. Returns the
// step (its p-value the extreme-value test of the largest one) or nothing.
std::optional<DiagnoseStep> outlier_step(const Rocket& rocket, const std::vector<Effect>& current,
                                         const ExtendedFit& now, DiagnoseResult& result,
                                         const DiagnoseOptions& options) {
  // `outliers` is one of the catalog's candidates: tested at the per-candidate level of a
  // selection round (Bonferroni over the whole catalog, §S).
  const double level = options.significance / static_cast<double>(effect_count());
  std::vector<OutlierSample> found = find_outliers(result.samples_used, now, level, options.noise_mrad);
  if (found.empty()) return std::nullopt;
  const FitSamples cleaned = without(result.samples_used, found);
  const ExtendedModel model(rocket, current);
  DiagnoseStep step;
  step.added = outliers_effect();
  step.fit = fit_extended(model, cleaned, carry_over(now, model));
  double z_max = 0.0;
  for (const OutlierSample& o : found) z_max = std::max(z_max, o.size_sigma);
  step.p_value = extreme_p_value(z_max, result.samples_used.size());
  result.samples_used = cleaned;
  result.outliers.insert(result.outliers.end(), found.begin(), found.end());
  if (std::find(result.effects_found.begin(), result.effects_found.end(), "outliers") == result.effects_found.end())
    result.effects_found.push_back("outliers");
  return step;
}

// One forward-selection round (§S): every untried candidate added to `current` and tested.
// Returns the index of the chosen candidate in `tests`, or -1.
int selection_round(const Rocket& rocket, const std::vector<Effect>& current, const std::vector<Effect>& untried,
                    const ExtendedFit& now, const FitSamples& samples, const DiagnoseOptions& options,
                    std::vector<CandidateTest>& tests, std::vector<ExtendedFit>& fits,
                    std::vector<RangeRefusal>& refusals, std::vector<DiagnoseResult::RefusedReading>& readings) {
  // Every candidate is tested at significance / (number of candidates) (Bonferroni), so
  // that a clean flight names nothing with probability at least 1 - significance per step.
  const double level = options.significance / static_cast<double>(untried.size());
  for (Effect e : untried) {
    std::vector<Effect> trial = current;
    trial.push_back(e);
    const ExtendedModel model(rocket, trial);
    CandidateTest test{e};
    try {
      ExtendedFit f = fit_extended(model, samples, carry_over(now, model));
      const rt::TestResult ft = rt::f_test(now.rss, f.rss, now.p, f.p, f.n);
      test.rss = f.rss;
      test.bic = f.bic;
      test.f_statistic = ft.statistic;
      test.p_value = ft.p_value;
      // An estimate outside its physical range is no explanation, however well it fits.
      test.refused = range_refusal(f.params, f.theta);
      const bool passes = ft.p_value < level && f.bic < now.bic;
      test.significant = passes && !test.refused;
      if (passes && test.refused &&
          std::none_of(refusals.begin(), refusals.end(), [&](const RangeRefusal& r) { return r.effect == e; })) {
        refusals.push_back(*test.refused);
        readings.push_back({model.effects(), f});
      }
      fits.push_back(std::move(f));
    } catch (const FitError&) {
      test.rss = std::numeric_limits<double>::infinity();
      test.bic = std::numeric_limits<double>::infinity();
      fits.emplace_back();
    }
    tests.push_back(test);
  }
  int best = -1;
  for (std::size_t i = 0; i < tests.size(); ++i)
    if (tests[i].significant && (best < 0 || tests[i].bic < tests[static_cast<std::size_t>(best)].bic))
      best = static_cast<int>(i);
  return best;
}

// §L: effect sets of the final size that explain the data as well as the chosen one: one
// round's choice swapped for a candidate of that round that was significant and within
// kEquivalentBic of it, the whole set refitted, kept when its BIC is still within the margin.
void find_alternatives(const Rocket& rocket, DiagnoseResult& result) {
  const ExtendedFit& last = result.final_step().fit;
  std::vector<Effect> chosen;
  for (const DiagnoseStep& s : result.steps)
    if (s.added && !is_data_defect(*s.added)) chosen.push_back(*s.added);
  std::vector<std::vector<Effect>> seen = {chosen};
  std::sort(seen.front().begin(), seen.front().end());
  for (const DiagnoseStep& s : result.steps) {
    if (!s.added || is_data_defect(*s.added)) continue;
    double chosen_bic = std::numeric_limits<double>::infinity();
    for (const CandidateTest& c : s.candidates)
      if (c.effect == *s.added) chosen_bic = c.bic;
    for (const CandidateTest& c : s.candidates) {
      if (c.effect == *s.added || !c.significant || !(c.bic - chosen_bic < kEquivalentBic)) continue;
      std::vector<Effect> set = chosen;
      std::replace(set.begin(), set.end(), *s.added, c.effect);
      std::sort(set.begin(), set.end());
      if (std::find(seen.begin(), seen.end(), set) != seen.end()) continue;
      seen.push_back(set);
      const ExtendedModel model(rocket, set);
      try {
        const ExtendedFit f = fit_extended(model, result.samples_used, carry_over(last, model));
        if (!(f.bic - last.bic < kEquivalentBic) || range_refusal(f.params, f.theta)) continue;
        std::vector<std::string> names;
        for (Effect e : set) names.push_back(effect_info(e).name);
        if (!result.outliers.empty()) names.push_back("outliers");
        result.alternatives.push_back(names);
        result.alternative_bic.push_back(f.bic);
      } catch (const FitError&) {
        continue;
      }
    }
  }
}

}  // namespace

DiagnoseResult diagnose(const Rocket& rocket, const FitSamples& samples, const DiagnoseOptions& options) {
  std::vector<Effect> pool = options.candidates;
  if (pool.empty())
    for (const EffectInfo& info : effect_catalog()) pool.push_back(info.effect);
  // The data defect (outliers) is looked for outside the selection rounds (§12).
  const bool look_for_outliers = std::any_of(pool.begin(), pool.end(), is_data_defect);
  std::erase_if(pool, is_data_defect);

  // The fit's identifiability rule (docs/fitting.md §3): what lever-fit refuses, diagnose refuses.
  check_sampling(*shared_two_body_model(rocket), samples);
  DiagnoseResult result;
  result.samples_used = samples;
  const ExtendedModel base_model(rocket, {});
  DiagnoseStep base;
  base.fit = fit_extended(base_model, samples, base_model.neutral_theta(Params::Zero()));
  result.steps.push_back(base);
  result.base_diagnostics = diagnose_residuals(rocket, samples, base.fit, options.noise_mrad);

  std::vector<Effect> current;
  // Gross samples first, so that they do not steer the selection (§12).
  if (look_for_outliers)
    if (auto step = outlier_step(rocket, current, result.steps.back().fit, result, options))
      result.steps.push_back(std::move(*step));
  for (int round = 0; round < options.max_effects; ++round) {
    std::vector<Effect> untried;
    for (Effect e : pool)
      if (std::find(current.begin(), current.end(), e) == current.end()) untried.push_back(e);
    if (untried.empty()) break;
    std::vector<CandidateTest> tests;
    std::vector<ExtendedFit> fits;
    const int best = selection_round(rocket, current, untried, result.steps.back().fit, result.samples_used, options,
                                     tests, fits, result.refusals, result.refused_readings);
    if (best < 0) {
      result.rejected = tests;
      result.rejected_fits = std::move(fits);
      break;
    }
    DiagnoseStep step;
    step.added = tests[static_cast<std::size_t>(best)].effect;
    step.fit = std::move(fits[static_cast<std::size_t>(best)]);
    step.f_statistic = tests[static_cast<std::size_t>(best)].f_statistic;
    step.p_value = tests[static_cast<std::size_t>(best)].p_value;
    step.candidates = tests;
    current.push_back(*step.added);
    result.effects_found.push_back(effect_info(*step.added).name);
    result.steps.push_back(std::move(step));
  }
  // An effect refused in one round and named in a later one within its range is no refusal.
  const auto named = [&](Effect e) { return std::find(current.begin(), current.end(), e) != current.end(); };
  for (std::size_t i = result.refusals.size(); i-- > 0;) {
    if (!named(result.refusals[i].effect)) continue;
    result.refusals.erase(result.refusals.begin() + static_cast<std::ptrdiff_t>(i));
    result.refused_readings.erase(result.refused_readings.begin() + static_cast<std::ptrdiff_t>(i));
  }
  // Outliers that a large missing effect hid in the base residual show once it is modelled.
  if (look_for_outliers && result.outliers.empty())
    if (auto step = outlier_step(rocket, current, result.steps.back().fit, result, options))
      result.steps.push_back(std::move(*step));

  const ExtendedFit& last = result.final_step().fit;
  result.final_diagnostics = diagnose_residuals(rocket, result.samples_used, last, options.noise_mrad);
  result.checks = residual_checks(result.samples_used, last, result.final_diagnostics, options);
  result.verdict_significance = options.verdict_significance;
  const bool passes = std::none_of(result.checks.begin(), result.checks.end(), [](const auto& c) { return c.rejected; });
  if (!passes) {
    result.verdict = Verdict::kUnexplained;
    result.unexplained =
        describe_leftover(result.samples_used, last, result.final_diagnostics, result.checks, options);
  } else {
    result.verdict = result.effects_found.empty() ? Verdict::kComplete : Verdict::kExplained;
  }
  find_alternatives(rocket, result);
  // C of the final model's rocket (the momentum form does not depend on the joint, §M).
  result.c_factor = shared_two_body_model(rocket)->momentum_c_factor();
  result.headline = diagnose_headline(rocket, result, options);
  return result;
}


namespace {

/// The record's samples after its t_eog, diagnosed (no data-quality handling).
DiagnoseResult diagnose_as_given(const LeverRecord& record, const Rocket& rocket, const DiagnoseOptions& options) {
  const FitSamples samples = select_samples(record);
  if (static_cast<int>(samples.size()) <= kNumParams)
    throw InputError(record.source, 0, 0,
                     fmt::format("{} samples cannot determine the {} parameters of the base model", samples.size(),
                                 kNumParams));
  try {
    return diagnose(rocket, samples, options);
  } catch (const FitError& e) {
    // The message every front end prints, as fit_flight words it (report/flight.hpp).
    throw FitError(fmt::format("{}: fit failed: {}", record.source, e.what()));
  }
}

RateVector headline_total(const Headline& h) {
  RateVector r = h.total;
  r.magnitude_mrad_s = h.total_rate_mrad_s;
  r.sigma_mrad_s = h.total_sigma_mrad_s;
  return r;
}

}  // namespace

DiagnoseResult diagnose_flight(const LeverRecord& record, const Rocket& rocket, const DiagnoseOptions& options) {
  std::shared_ptr<const TwoBodyModel> model;
  try {
    model = shared_two_body_model(rocket);
  } catch (const ModelError& e) {
    throw InputError(record.source, 0, 0, e.what());
  }
  const RecordQuality quality = check_record(record);
  DiagnoseResult result = diagnose_as_given(quality.excluded > 0 ? quality.handled : record, rocket, options);
  DataQuality& dq = result.data_quality;
  dq.findings = quality.findings;
  dq.excluded = quality.excluded;
  // The noise-level criterion judges the data's own scatter, never a given noise figure.
  for (QualityFinding& f : fit_plausibility(*model, result.samples_used)) dq.findings.push_back(std::move(f));
  if (dq.handled()) {
    dq.after = headline_total(result.headline);
    try {
      dq.before = headline_total(diagnose_as_given(record_as_given(record), rocket, options).headline);
    } catch (const std::exception& e) {
      dq.before_note = e.what();
    }
  }
  for (const QualityFinding& f : dq.findings) result.warnings.push_back(quality_warning(f));
  if (result.verdict == Verdict::kUnexplained && !dq.findings.empty()) {
    // What the record's own checks found comes first among the causes outside the catalog.
    result.unexplained.causes.insert(result.unexplained.causes.begin(),
                                     fmt::format("the data-quality checks found: the {} channel: {}",
                                                 dq.findings.front().channel, dq.findings.front().detail));
  }
  return result;
}

}  // namespace lever
