// `lever-fit plan` (cli_plan.hpp): the plan value, its text and JSON views and the command.
// Method: docs/plan.md.
#include "lever/app/cli_plan.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "lever/app/cli_fit.hpp"
#include "lever/report/diagnosis_report.hpp"
#include "lever/errors.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/estimation/mallaunch.hpp"

namespace lever {

namespace {

const char* quantity_key(PlanSweep::Quantity q) { return q == PlanSweep::Quantity::kRate ? "rate_hz" : "t_end_ms"; }
const char* quantity_unit(PlanSweep::Quantity q) { return q == PlanSweep::Quantity::kRate ? "Hz" : "ms"; }

std::vector<double> cut(const std::vector<double>& t_ms, double t_end_ms) {
  std::vector<double> out;
  for (double t : t_ms)
    if (t <= t_end_ms + 1e-9) out.push_back(t);
  return out;
}

}  // namespace

FitSamples plan_samples(const PlanRequest& r, std::optional<double> rate_hz, std::optional<double> t_end_ms) {
  if (t_end_ms && !(std::isfinite(*t_end_ms) && *t_end_ms > 0.0))
    throw std::invalid_argument(fmt::format("--t-end-ms: the record must end after EOG (got {} ms)", *t_end_ms));
  std::vector<double> tp, ty;
  if (r.pitch_times_ms) {
    const double end = t_end_ms.value_or(std::numeric_limits<double>::infinity());
    tp = cut(*r.pitch_times_ms, end);
    ty = cut(*r.yaw_times_ms, end);
  } else {
    const double rate = rate_hz.value_or(kPlanDefaultRate_hz);
    const double end = t_end_ms.value_or(kPlanDefaultTEnd_ms);
    if (!(std::isfinite(rate) && rate > 0.0))
      throw std::invalid_argument(fmt::format("--rate-hz: must be a positive frame rate (got {})", rate));
    const double n = std::floor(end * 1e-3 * rate + 1e-9) + 1;
    if (n > 2e6) throw std::invalid_argument(fmt::format("--rate-hz {} over {} ms: more than 2 million samples", rate, end));
    for (int i = 0; i < static_cast<int>(n); ++i) tp.push_back(i * 1e3 / rate);
    ty = tp;
  }
  if (!r.pitch) tp.clear();
  if (!r.yaw) ty.clear();
  const std::size_t total = tp.size() + ty.size();
  if (total < static_cast<std::size_t>(kNumParams) + 1)
    throw std::invalid_argument(fmt::format(
        "the sampling gives {} samples, fewer than the {} parameters plus one residual degree of freedom", total,
        kNumParams));
  return make_samples(tp, std::vector<double>(tp.size(), 0.0), ty, std::vector<double>(ty.size(), 0.0));
}

namespace {

PlanPoint evaluate(const PlanRequest& r, const TwoBodyModel& model, std::optional<double> rate_hz,
                   std::optional<double> t_end_ms, const std::vector<Effect>& effects) {
  const FitSamples samples = plan_samples(r, rate_hz, t_end_ms);
  PlanPoint p;
  p.rate_hz = r.pitch_times_ms ? 0.0 : rate_hz.value_or(kPlanDefaultRate_hz);
  p.pitch_samples = static_cast<int>(samples.pitch.size());
  p.yaw_samples = static_cast<int>(samples.yaw.size());
  double last = 0.0;
  for (const auto* ch : {&samples.pitch, &samples.yaw})
    if (!ch->time_ms.empty()) last = std::max(last, ch->time_ms.back());
  p.t_end_ms = last;
  try {
    p.covariance = cramer_rao_covariance(model, samples, r.noise_mrad, r.noise_mrad);
  } catch (const FitError& e) {
    throw std::invalid_argument(e.what());
  }
  p.sigma = p.covariance.diagonal().cwiseSqrt();
  for (int a = 0; a < kNumParams; ++a)
    for (int b = 0; b < kNumParams; ++b) p.correlation(a, b) = p.covariance(a, b) / (p.sigma(a) * p.sigma(b));
  const Mallaunch m = mallaunch(model, r.eog_display, p.covariance);
  p.mallaunch_mrad_s = m.magnitude_mrad_s;
  p.mallaunch_sigma_mrad_s = m.sigma_mrad_s;
  p.c_factor = m.c_factor;
  if (!effects.empty()) {
    const ExtendedModel base(r.rocket, {});
    const DetectionContext context{{}, base.neutral_theta(to_si(r.eog_display))};
    p.limits = detection_limits(r.rocket, samples, context, r.noise_mrad, effects, r.criterion);
  }
  return p;
}

std::vector<double> log_points(const PlanSweep& s) {
  std::vector<double> v;
  for (int i = 0; i < s.points; ++i) v.push_back(s.lo * std::pow(s.hi / s.lo, i / double(s.points - 1)));
  return v;
}

PlanSweepRow sweep_row(const PlanRequest& r, const TwoBodyModel& model, PlanSweep::Quantity q, double value) {
  const bool rate = q == PlanSweep::Quantity::kRate;
  const PlanPoint p = evaluate(r, model, rate ? std::optional<double>(value) : r.rate_hz,
                               rate ? r.t_end_ms : std::optional<double>(value), {r.sweep_effect});
  return {q, value, p.pitch_samples + p.yaw_samples, p.mallaunch_sigma_mrad_s, p.limits.front().value};
}

// The lowest value of the swept quantity reaching the target: the first grid point that
// reaches it, then bisection (on a log scale) between it and the grid point before.
PlanTargetAnswer cheapest(const PlanRequest& r, const TwoBodyModel& model, const PlanSweep& s,
                          const std::vector<PlanSweepRow>& rows, double target) {
  PlanTargetAnswer a{s.quantity, std::nullopt, 0, 0.0};
  std::size_t k = 0;
  while (k < rows.size() && !(rows[k].mallaunch_sigma_mrad_s <= target)) ++k;
  if (k == rows.size()) return a;
  double hi = rows[k].value;
  PlanSweepRow best = rows[k];
  if (k > 0) {
    double lo = rows[k - 1].value;
    for (int it = 0; it < 40 && hi / lo > 1.0 + 1e-4; ++it) {
      const double mid = std::sqrt(lo * hi);
      const PlanPoint p = evaluate(r, model, s.quantity == PlanSweep::Quantity::kRate ? std::optional<double>(mid) : r.rate_hz,
                                   s.quantity == PlanSweep::Quantity::kRate ? r.t_end_ms : std::optional<double>(mid), {});
      if (p.mallaunch_sigma_mrad_s <= target) {
        hi = mid;
        best = {s.quantity, mid, p.pitch_samples + p.yaw_samples, p.mallaunch_sigma_mrad_s, 0.0};
      } else {
        lo = mid;
      }
    }
  }
  a.value = hi;
  a.samples = best.samples;
  a.mallaunch_sigma_mrad_s = best.mallaunch_sigma_mrad_s;
  return a;
}

}  // namespace

PlanResult make_plan(const PlanRequest& given) {
  PlanRequest request = given;
  if (request.criterion.candidates == 0) request.criterion.candidates = selection_candidates();
  if (!(std::isfinite(request.noise_mrad) && request.noise_mrad > 0.0))
    throw std::invalid_argument(
        fmt::format("--noise-mrad: the noise must be a positive number of mrad (got {})", request.noise_mrad));
  if (!request.pitch && !request.yaw) throw std::invalid_argument("--pitch-only and --yaw-only exclude each other");
  for (const PlanSweep& s : request.sweeps) {
    if (!(std::isfinite(s.lo) && std::isfinite(s.hi) && s.lo > 0.0 && s.lo < s.hi))
      throw std::invalid_argument(fmt::format("--sweep {}: the range needs 0 < lo < hi (got {}:{})",
                                              s.quantity == PlanSweep::Quantity::kRate ? "rate" : "t_end", s.lo, s.hi));
    if (s.points < 2 || s.points > 200)
      throw std::invalid_argument(fmt::format("--sweep: 2 to 200 points (got {})", s.points));
    if (s.quantity == PlanSweep::Quantity::kRate && request.pitch_times_ms)
      throw std::invalid_argument("--sweep rate needs a uniform sampling, not --times-ms");
  }
  if (request.target_sigma_mrad_s && !(*request.target_sigma_mrad_s > 0.0))
    throw std::invalid_argument(
        fmt::format("--target-sigma-mrad-s: must be positive (got {})", *request.target_sigma_mrad_s));

  PlanResult out;
  out.request = request;
  TwoBodyModel model = [&] {
    try {
      return TwoBodyModel(request.rocket);
    } catch (const ModelError& e) {
      throw std::invalid_argument(e.what());
    }
  }();
  std::vector<Effect> all;
  for (const EffectInfo& e : effect_catalog()) all.push_back(e.effect);
  out.point = evaluate(request, model, request.rate_hz, request.t_end_ms, all);
  for (const PlanSweep& s : request.sweeps) {
    std::vector<PlanSweepRow> rows;
    for (double v : log_points(s)) rows.push_back(sweep_row(request, model, s.quantity, v));
    if (request.target_sigma_mrad_s) out.target.push_back(cheapest(request, model, s, rows, *request.target_sigma_mrad_s));
    out.sweep.insert(out.sweep.end(), rows.begin(), rows.end());
  }
  return out;
}

namespace {

std::string limit_phrase(const DetectionLimit& l) {
  if (std::isnan(l.value)) return fmt::format("{}: no detection limit ({})", l.effect_name, l.note);
  if (!l.finite()) return fmt::format("{}: not detectable ({})", l.effect_name, l.note);
  if (l.unit == "1")
    return fmt::format("{}: an error of {} below {:.3g}% would not be seen", l.effect_name, l.parameter,
                       100.0 * l.value);
  return fmt::format("{}: {} below {:.3g} {} would not be seen", l.effect_name, l.parameter, l.value, l.unit);
}

std::string sampling_text(const PlanResult& plan) {
  const PlanRequest& r = plan.request;
  const PlanPoint& p = plan.point;
  const std::string counts = fmt::format("{} pitch + {} yaw samples", p.pitch_samples, p.yaw_samples);
  if (r.pitch_times_ms)
    return fmt::format("instants of {} up to {:.1f} ms ({})", r.times_source, p.t_end_ms, counts);
  return fmt::format("uniform {:g} Hz over 0..{:g} ms ({})", p.rate_hz, r.t_end_ms.value_or(kPlanDefaultTEnd_ms),
                     counts);
}

}  // namespace

std::string format_plan(const PlanResult& plan) {
  const PlanRequest& r = plan.request;
  const PlanPoint& p = plan.point;
  std::string out = fmt::format("lever-fit plan: rocket {}, {}, noise {:g} mrad per sample\n\n", r.rocket_name,
                                sampling_text(plan), r.noise_mrad);
  out += "Assumed EOG state (display units)\n ";
  for (int j = 0; j < kNumParams; ++j)
    out += fmt::format(" {} = {:g} {}", param_names()[static_cast<std::size_t>(j)], r.eog_display(j),
                       param_units()[static_cast<std::size_t>(j)]);
  out += "\n\nPredicted 1-sigma (Cramer-Rao, white noise)\n";
  const ExtendedModel base(r.rocket, {});
  for (int j = 0; j < kNumParams; ++j)
    out += fmt::format("  {:<22} {:>10.4g} {}\n", base.params()[static_cast<std::size_t>(j)].name, p.sigma(j),
                       param_units()[static_cast<std::size_t>(j)]);
  out += fmt::format("  {:<22} {:>10.4g} mrad/s   (|omega'| = {:.1f} mrad/s at the assumed state, C = {:.4f};\n",
                     "mallaunch_rate_mrad_s", p.mallaunch_sigma_mrad_s, p.mallaunch_mrad_s, p.c_factor);
  out += fmt::format("  {:<22} {:>10}          the 10 mrad/s goal is resolved at 3 sigma: {})\n", "", "",
                     3.0 * p.mallaunch_sigma_mrad_s < 10.0 ? "yes" : "no");
  out += "\nCorrelations\n  ";
  for (int j = 0; j < kNumParams; ++j) out += fmt::format("{:>14}", param_names()[static_cast<std::size_t>(j)]);
  out += "\n";
  for (int a = 0; a < kNumParams; ++a) {
    out += fmt::format("  {:<14}", param_names()[static_cast<std::size_t>(a)]);
    for (int b = 0; b < kNumParams; ++b) out += fmt::format("{:>14.3f}", p.correlation(a, b));
    out += "\n";
  }
  out += fmt::format("\nDetection limits (power {:g}; diagnose's rule: F-test at {:g} / {} candidates and a lower BIC)\n",
                     r.criterion.power, r.criterion.significance, r.criterion.candidates);
  for (const DetectionLimit& l : p.limits) out += "  " + limit_phrase(l) + "\n";
  if (!plan.sweep.empty()) {
    const std::string eff = effect_info(r.sweep_effect).name;
    const auto& params = effect_info(r.sweep_effect).params;
    const std::string unit = params.empty() ? "" : (params.front().unit == "1" ? "(factor - 1)" : params.front().unit);
    out += fmt::format("\nSweep (log-spaced; detection limit of {})\n", eff);
    out += fmt::format("  {:>12} {:>9} {:>22} {:>18}\n", "quantity", "samples", "sigma |omega'| mrad/s",
                       "limit " + unit);
    for (const PlanSweepRow& row : plan.sweep)
      out += fmt::format("  {:>9.4g} {:<2} {:>9} {:>22.4g} {:>18.4g}\n", row.value, quantity_unit(row.quantity),
                         row.samples, row.mallaunch_sigma_mrad_s, row.detection_limit);
  }
  if (r.target_sigma_mrad_s) {
    out += fmt::format("\nTarget sigma(|omega'|) <= {:g} mrad/s\n", *r.target_sigma_mrad_s);
    if (plan.target.empty())
      out += fmt::format("  this plan: {} ({:.4g} mrad/s); give --sweep to search for the cheapest setting\n",
                         p.mallaunch_sigma_mrad_s <= *r.target_sigma_mrad_s ? "reached" : "NOT reached",
                         p.mallaunch_sigma_mrad_s);
    for (const PlanTargetAnswer& a : plan.target) {
      if (a.value)
        out += fmt::format("  lowest {} reaching it: {:.4g} {} ({} samples, sigma {:.4g} mrad/s)\n",
                           quantity_key(a.quantity), *a.value, quantity_unit(a.quantity), a.samples,
                           a.mallaunch_sigma_mrad_s);
      else
        out += fmt::format("  {}: not reached within the swept range\n", quantity_key(a.quantity));
    }
  }
  return out;
}

namespace {

nlohmann::ordered_json number_or_null(double v) {
  return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr);
}

}  // namespace

nlohmann::ordered_json plan_json(const PlanResult& plan) {
  using json = nlohmann::ordered_json;
  const PlanRequest& r = plan.request;
  const PlanPoint& p = plan.point;
  const ExtendedModel base(r.rocket, {});
  json j;
  j["schema"] = "lever-fit-plan/1";
  j["rocket"] = r.rocket_name;
  json s = {{"kind", r.pitch_times_ms ? "instants" : "uniform"}};
  if (r.pitch_times_ms) s["source"] = r.times_source;
  else s["rate_hz"] = p.rate_hz;
  s["t_end_ms"] = p.t_end_ms;
  s["pitch_samples"] = p.pitch_samples;
  s["yaw_samples"] = p.yaw_samples;
  j["sampling"] = s;
  j["noise_mrad"] = r.noise_mrad;
  json eog = json::object(), sigma = json::object();
  for (int k = 0; k < kNumParams; ++k) {
    eog[base.params()[static_cast<std::size_t>(k)].name] = r.eog_display(k);
    sigma[base.params()[static_cast<std::size_t>(k)].name] = p.sigma(k);
  }
  sigma["mallaunch_rate_mrad_s"] = p.mallaunch_sigma_mrad_s;
  j["eog"] = eog;
  j["sigma"] = sigma;
  json corr = json::array();
  for (int a = 0; a < kNumParams; ++a) {
    json row = json::array();
    for (int b = 0; b < kNumParams; ++b) row.push_back(p.correlation(a, b));
    corr.push_back(row);
  }
  j["correlation"] = corr;
  j["mallaunch"] = {{"rate_mrad_s", p.mallaunch_mrad_s}, {"c_factor", p.c_factor}, {"goal_mrad_s", 10.0}};
  j["detection"] = {{"power", r.criterion.power}, {"significance", r.criterion.significance},
                    {"candidates", r.criterion.candidates}};
  j["detection_limits"] = detection_limits_json(p.limits);
  if (!plan.sweep.empty()) {
    json rows = json::array();
    for (const PlanSweepRow& row : plan.sweep)
      rows.push_back({{"quantity", quantity_key(row.quantity)}, {"value", row.value}, {"samples", row.samples},
                      {"mallaunch_sigma_mrad_s", row.mallaunch_sigma_mrad_s},
                      {"detection_limit", {{"effect", effect_info(r.sweep_effect).name},
                                           {"value", number_or_null(row.detection_limit)}}}});
    j["sweep"] = rows;
  }
  if (r.target_sigma_mrad_s) {
    json t = {{"sigma_mrad_s", *r.target_sigma_mrad_s},
              {"reached_by_plan", p.mallaunch_sigma_mrad_s <= *r.target_sigma_mrad_s}};
    json answers = json::array();
    for (const PlanTargetAnswer& a : plan.target)
      answers.push_back({{"quantity", quantity_key(a.quantity)},
                         {"value", a.value ? json(*a.value) : json(nullptr)},
                         {"samples", a.samples},
                         {"mallaunch_sigma_mrad_s", a.mallaunch_sigma_mrad_s}});
    t["cheapest"] = answers;
    j["target"] = t;
  }
  return j;
}

void read_plan_times(const std::string& path, std::vector<double>& pitch_ms, std::vector<double>& yaw_ms) {
  const LeverRecord rec = read_lever_csv(path);
  pitch_ms.clear();
  yaw_ms.clear();
  for (double t : rec.pitch.time_ms) pitch_ms.push_back(t - rec.t_eog_ms);
  for (double t : rec.yaw.time_ms) yaw_ms.push_back(t - rec.t_eog_ms);
}

namespace {

std::vector<double> parse_list(const std::string& text, std::size_t count, const char* flag) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double x = 0.0;
    try {
      x = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || !std::isfinite(x))
      throw std::invalid_argument(fmt::format("{}: '{}' is not a number", flag, item));
    v.push_back(x);
  }
  if (v.size() != count)
    throw std::invalid_argument(fmt::format("{}: expected {} comma-separated numbers (got '{}')", flag, count, text));
  return v;
}

PlanSweep parse_sweep(const std::string& text) {
  const auto eq = text.find('=');
  if (eq == std::string::npos)
    throw std::invalid_argument(fmt::format("--sweep: '{}' is not NAME=LO:HI[:POINTS] (NAME rate or t_end)", text));
  const std::string name = text.substr(0, eq);
  PlanSweep s;
  if (name == "rate") s.quantity = PlanSweep::Quantity::kRate;
  else if (name == "t_end") s.quantity = PlanSweep::Quantity::kTEnd;
  else throw std::invalid_argument(fmt::format("--sweep: unknown quantity '{}' (use rate or t_end)", name));
  std::string range = text.substr(eq + 1);
  std::replace(range.begin(), range.end(), ':', ',');
  const auto parts = std::count(range.begin(), range.end(), ',') + 1;
  if (parts != 2 && parts != 3)
    throw std::invalid_argument(fmt::format("--sweep: '{}' is not NAME=LO:HI[:POINTS]", text));
  const std::vector<double> v = parse_list(range, static_cast<std::size_t>(parts), "--sweep");
  s.lo = v[0];
  s.hi = v[1];
  if (parts == 3) {
    if (v[2] != std::floor(v[2])) throw std::invalid_argument("--sweep: the number of points must be an integer");
    s.points = static_cast<int>(std::clamp(v[2], -1.0, 1e6));
  }
  return s;
}

}  // namespace

int run_plan_command(int argc, char** argv, std::ostream& out, std::ostream& err) {
  CLI::App app{"lever-fit plan: predicted 1-sigma of the six parameters and of the mallaunch rate |omega'|\n"
               "(Cramer-Rao), their correlations and the detection limit of every catalog effect for a proposed\n"
               "optical-lever sampling, before the flight (docs/plan.md).",
               "lever-fit plan"};
  std::string rocket_flag = "gem8", times_path, eog_text, alpha_text, plot_path, effect_name = "joint_stiffness";
  std::vector<std::string> sweep_texts;
  double rate = 0, t_end = 0, noise = 0.1, target = 0, significance = 0.01;
  bool pitch_only = false, yaw_only = false, json = false;
  app.add_option("--rocket", rocket_flag, "rocket preset (gem7, gem8) or rocket TOML file")->capture_default_str();
  auto* o_rate = app.add_option("--rate-hz", rate, "uniform sampling at this frame rate [Hz] (default 1000)");
  auto* o_times = app.add_option("--times-ms", times_path,
                                 "use the sample instants of a lever-csv file (per channel; its angles are ignored)");
  o_rate->excludes(o_times);
  auto* o_tend = app.add_option("--t-end-ms", t_end, "last instant after EOG [ms] (default 250; with --times-ms a cut)");
  app.add_option("--noise-mrad", noise, "noise 1-sigma per sample [mrad]")->capture_default_str();
  app.add_flag("--pitch-only", pitch_only, "only the pitch channel is recorded");
  app.add_flag("--yaw-only", yaw_only, "only the yaw channel is recorded");
  auto* o_eog = app.add_option("--eog", eog_text,
                               "assumed EOG state theta_n0,psi_n0 [mrad],theta_rate_n0,psi_rate_n0 [mrad/s] "
                               "(default: the seed paper's GEM 8 estimates)");
  auto* o_alpha = app.add_option("--alpha-mrad", alpha_text, "assumed thrust misalignment y,z [mrad]");
  app.add_flag("--json", json, "print the plan as JSON (schema lever-fit-plan/1)");
  app.add_option("--plot", plot_path, "figure of the sweep curves with the target line: FILE.png or FILE.svg");
  app.add_option("--sweep", sweep_texts, "rate=LO:HI[:N] or t_end=LO:HI[:N], log-spaced (default 12 points); repeatable")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  app.add_option("--sweep-effect", effect_name, "the detection limit tabulated in the sweep")->capture_default_str();
  auto* o_target = app.add_option("--target-sigma-mrad-s", target,
                                  "goal for sigma(|omega'|) [mrad/s]: the cheapest swept setting reaching it");
  app.add_option("--significance", significance, "diagnose's significance level (as its --significance)")
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    out << app.help();
    return kExitOk;
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) {
      out << app.help();
      return kExitOk;
    }
    print_error(err, std::string(e.what()) + " (see lever-fit plan --help)");
    return kExitUsage;
  }

  PlanRequest r;
  try {
    r.rocket = resolve_rocket(rocket_flag);
    r.rocket_name = rocket_flag;
    if (o_rate->count() > 0) r.rate_hz = rate;
    if (o_tend->count() > 0) r.t_end_ms = t_end;
    if (!times_path.empty()) {
      std::vector<double> tp, ty;
      read_plan_times(times_path, tp, ty);
      r.pitch_times_ms = tp;
      r.yaw_times_ms = ty;
      r.times_source = times_path;
    }
  } catch (const InputError& e) {
    print_error(err, e.what());
    return kExitInput;
  } catch (const std::exception& e) {
    print_error(err, fmt::format("--rocket {}: {}", rocket_flag, e.what()));
    return kExitInput;
  }
  PlanResult plan;
  try {
    if (pitch_only && yaw_only) throw std::invalid_argument("--pitch-only and --yaw-only exclude each other");
    r.pitch = !yaw_only;
    r.yaw = !pitch_only;
    r.noise_mrad = noise;
    const Params paper = [] {
      Params p;
      p << 0.8722, 0.1947, -387.0, 128.5, 0.685, 3.214;  // seed paper, GEM 8 least squares
      return p;
    }();
    r.eog_display = paper;
    if (o_eog->count() > 0) r.eog_display.head<4>() = Eigen::Vector4d(parse_list(eog_text, 4, "--eog").data());
    if (o_alpha->count() > 0) r.eog_display.tail<2>() = Eigen::Vector2d(parse_list(alpha_text, 2, "--alpha-mrad").data());
    const auto eff = effect_from_name(effect_name);
    if (!eff) throw std::invalid_argument(fmt::format("--sweep-effect: unknown effect '{}'", effect_name));
    r.sweep_effect = *eff;
    if (!(significance > 0.0 && significance < 1.0))
      throw std::invalid_argument(fmt::format("--significance must be between 0 and 1 (got {})", significance));
    r.criterion.significance = significance;
    r.criterion.candidates = selection_candidates();
    for (const std::string& s : sweep_texts) r.sweeps.push_back(parse_sweep(s));
    if (o_target->count() > 0) r.target_sigma_mrad_s = target;
    if (!plot_path.empty()) {
      const std::string ext = std::filesystem::path(plot_path).extension().string();
      if (ext != ".png" && ext != ".svg")
        throw std::invalid_argument(fmt::format("--plot: {}: unsupported format (use a .png or .svg file name)", plot_path));
      if (r.sweeps.empty()) throw std::invalid_argument("--plot draws the sweep curves: give --sweep");
    }
    plan = make_plan(r);
  } catch (const std::invalid_argument& e) {
    print_error(err, fmt::format("plan: {}", e.what()));
    return kExitUsage;
  }
  try {
    const std::string text = json ? plan_json(plan).dump(2) + "\n" : format_plan(plan);
    if (!plot_path.empty()) write_plan_plot(plot_path, plan);
    out << text;
    out.flush();
  } catch (const std::exception& e) {
    print_error(err, fmt::format("plan: {}", e.what()));
    return kExitFit;
  }
  return kExitOk;
}

}  // namespace lever
