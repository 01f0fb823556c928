// The views of a diagnosis: the readable report and the JSON, both from one
// typed DiagnoseResult. Statistics and physics: docs/diagnose.md.
#include "lever/report/diagnosis_report.hpp"
#include "lever/report/quality_report.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "lever/estimation/mallaunch.hpp"
#include "lever/report/goal_text.hpp"
#include "lever/report/whiteness_text.hpp"
#include "lever/report/report_json.hpp"

namespace lever {

namespace {

std::string step_name(const DiagnoseStep& step) {
  return step.added ? "+ " + effect_info(*step.added).name : "base two-body model";
}

std::string join(const std::vector<std::string>& names, const char* sep) {
  std::string s;
  for (const auto& n : names) {
    if (!s.empty()) s += sep;
    s += n;
  }
  return s;
}

// What the catalog's instrument effects cannot see (docs/diagnose.md §10, §11).
void identifiability_notes(std::string& out, const DiagnoseResult& r) {
  for (const EffectInfo& e : effect_catalog())
    if (std::find(r.effects_found.begin(), r.effects_found.end(), e.name) != r.effects_found.end())
      out += e.report_note;
}

/// One line when the headline's best model is not the selection's: scored against the nonlinear
/// simulation (large motion), a model the closed-form selection passed over fits better. "" else.
std::string best_differs(const Headline& h) {
  if (h.models.empty() || h.models.front().names == h.selected_names) return "";
  const ModelHeadline& best = h.models.front();
  const std::string best_names = best.names.empty() ? std::string("the base model") : join(best.names, " + ");
  const std::string selected = h.selected_names.empty() ? std::string("the base model") : join(h.selected_names, " + ");
  if (std::isnan(h.selected_bic))
    return fmt::format("the best model here is {} (BIC {:.1f}), not the selection's {}", best_names, best.bic, selected);
  // Never "better" between two numbers that print the same.
  if (fmt::format("{:.1f}", best.bic) == fmt::format("{:.1f}", h.selected_bic))
    return fmt::format("{}, {} fits as well as {} (BIC {:.1f} both);\n  the mallaunch rate below rests on "
                       "every credible model (docs/diagnose.md §M)",
                       h.large_motion_corrected ? "scored against the nonlinear simulation (large motion)"
                                                : "scored over every subset of the significant effects",
                       best_names, selected, best.bic);
  return fmt::format("{}, {} fits better than {} (BIC {:.1f} against {:.1f});\n  the mallaunch rate below "
                     "rests on the models that score best (docs/diagnose.md §M)",
                     h.large_motion_corrected ? "but scored against the nonlinear simulation (large motion)"
                                              : "but scored over every subset of the significant effects",
                     best_names, selected, best.bic, h.selected_bic);
}

/// The verdict's other models: the headline's credible set (docs/diagnose.md §M) less the
/// selection's own model, so that the verdict and the headline name the same models.
std::string credible_alternatives(const DiagnoseResult& r) {
  std::string alts;
  for (const ModelHeadline& m : r.headline.models) {
    if (m.names == r.headline.selected_names) continue;
    alts += fmt::format(", or credibly {} (weight {:.2f})", m.names.empty() ? std::string("the base model") : join(m.names, " + "),
                        m.weight);
  }
  return alts;
}

void verdict_block(std::string& out, const DiagnoseResult& r) {
  const std::string names = join(r.effects_found, " + ");
  const std::string alts = credible_alternatives(r);
  std::string lookalikes;
  for (const auto& a : r.alternatives) lookalikes += ", or equally " + join(a, " + ");
  if (r.verdict == Verdict::kComplete) {
    out += fmt::format("Verdict: complete: no missing effect; the residual passes every test (noise {:.4f} mrad).\n",
                       r.final_step().fit.noise_mrad);
  } else if (r.verdict == Verdict::kExplained) {
    out += fmt::format("Verdict: explained by {}{}; the residual then passes every test (noise {:.4f} mrad).\n", names,
                       alts, r.final_step().fit.noise_mrad);
  } else {
    out += fmt::format("Verdict: unexplained: {}; the final residual fails: {}.\n",
                       names.empty() ? std::string("no catalog effect is significant") : "named " + names + alts,
                       join(r.unexplained.failed_checks, ", "));
  }
  for (const RangeRefusal& x : r.refusals)
    out += fmt::format("  refused: {} (docs/diagnose.md \"Physical ranges\").\n", x.sentence);
  if (!r.alternatives.empty())
    out += fmt::format("  look-alikes: {}{}: this record cannot tell them apart (BIC within 2, docs/diagnose.md §L).\n",
                       names, lookalikes);
  if (const std::string best = best_differs(r.headline); !best.empty()) out += "  " + best + ".\n";
  if (!r.outliers.empty()) {
    out += fmt::format("  outliers left out of the fit ({}):\n", r.outliers.size());
    for (const auto& o : r.outliers)
      out += fmt::format("    {:<5} {:8.2f} ms  residual {:+.3f} mrad  {:.1f} sigma\n", o.channel, o.time_ms,
                         o.residual_mrad, o.size_sigma);
  }
  identifiability_notes(out, r);
  if (r.verdict != Verdict::kUnexplained) return;
  const Unexplained& u = r.unexplained;
  out += "What is left, and where\n";
  for (const auto& l : u.lines)
    out += fmt::format("  line {:7.2f} Hz in {}: amplitude {:.3f} mrad, false-alarm {:.2g}, {}\n", l.frequency_hz,
                       join(l.channels, " and "), l.amplitude_mrad, l.false_alarm,
                       l.model_frequency ? "at a model frequency: " + l.relation : std::string("unrelated to every model frequency"));
  for (const auto& o : u.outliers)
    out += fmt::format("  outlier {:<5} {:8.2f} ms: residual {:+.3f} mrad, {:.1f} sigma\n", o.channel, o.time_ms,
                       o.residual_mrad, o.size_sigma);
  for (const auto& t : u.trends)
    out += fmt::format("  trend in {}: {:+.4g} mrad/s (p = {:.2g})\n", t.channel, t.slope_mrad_s, t.p_value);
  for (const auto& w : u.windows)
    out += fmt::format("  window {:<5} {:7.2f} .. {:7.2f} ms beyond 3 sigma ({} samples, max |r| {:.3f} mrad)\n",
                       w.channel, w.t_start_ms, w.t_end_ms, w.samples, w.max_abs_mrad);
  out += "Plausible causes outside the catalog\n";
  for (const auto& c : u.causes) out += "  - " + c + "\n";
}

/// What is left of an unexplained record, in words ("a line at 246.7 Hz in pitch and yaw").
std::vector<std::string> leftover_parts(const Unexplained& u) {
  std::vector<std::string> parts;
  for (const auto& l : u.lines)
    parts.push_back(fmt::format("a line at {:.1f} Hz in {}{}", l.frequency_hz, join(l.channels, " and "),
                                l.model_frequency ? " (at " + l.relation + ")" : std::string()));
  for (const auto& t : u.trends) parts.push_back(fmt::format("a trend in {}", t.channel));
  if (!u.outliers.empty()) parts.push_back(fmt::format("{} outlier(s)", u.outliers.size()));
  if (!u.windows.empty()) parts.push_back(fmt::format("{} stretch(es) beyond 3 sigma", u.windows.size()));
  return parts;
}

// `level`: the one level of the report's residual tests (DiagnoseResult::check_level), so
// that no line calls a test failed that the verdict counts as passed.
void diagnostics_block(std::string& out, const char* title, const ResidualDiagnostics& d, double level) {
  out += fmt::format("{}\n", title);
  out += fmt::format("  noise (residual sigma) {:.4f} mrad; ", d.noise_mrad);
  if (d.windows.empty()) {
    out += "no sample beyond 3 sigma\n";
  } else {
    out += fmt::format("{} window(s) beyond 3 sigma:\n", d.windows.size());
    for (const auto& w : d.windows)
      out += fmt::format("    {:<5} {:7.2f} .. {:7.2f} ms  {:3d} samples  max |r| {:.3f} mrad\n", w.channel,
                         w.t_start_ms, w.t_end_ms, w.samples, w.max_abs_mrad);
  }
  out += fmt::format("  whiteness: {}; runs test p = {:.3g}\n",
                     whiteness_text(d.ljung_box.statistic, d.ljung_box.dof, d.ljung_box.p_value, level), d.runs.p_value);
  out += fmt::format("  trend: pitch slope p = {:.3g}, yaw slope p = {:.3g}\n", d.trend_pitch.p_value,
                     d.trend_yaw.p_value);
  for (const auto& l : d.lines)
    out += fmt::format("  line: {:<5} {:7.2f} Hz  power {:5.1f}  false-alarm {:.2g}  ~ {}\n", l.channel,
                       l.frequency_hz, l.power, l.false_alarm, l.relation);
}

/// What the record could not have seen: each catalog effect not named, with the smallest
/// size the selection would have named with the limits' power (docs/plan.md §2).
void limits_block(std::string& out, const std::vector<DetectionLimit>& limits, const Headline& h) {
  if (limits.empty()) return;
  const auto credible = [&](const std::string& name) {
    for (const ModelHeadline& m : h.models)
      if (std::find(m.names.begin(), m.names.end(), name) != m.names.end()) return true;
    return false;
  };
  out += "\nWhat this record could not have seen (90% power at the selection's level; docs/plan.md)\n";
  for (const DetectionLimit& l : limits) {
    if (std::isnan(l.value)) continue;  // no parameter to size (a data defect)
    if (credible(l.effect_name)) {
      // Seen: a credible model of the headline holds it (whatever its size alone would need).
      out += fmt::format("  {:<18} in a credible model of the headline (docs/diagnose.md §M)\n", l.effect_name);
      continue;
    }
    if (std::isinf(l.value)) {
      out += fmt::format("  {:<18} not detectable at any size on this record{}{}\n", l.effect_name,
                         l.note.empty() ? "" : ": ", l.note);
      continue;
    }
    const std::string unit = l.unit == "1" ? "" : " " + l.unit;  // a factor has no unit to print
    out += fmt::format("  {:<18} {} below {:.3g}{} would not have been seen\n", l.effect_name, l.parameter, l.value,
                       unit);
  }
}

std::string models_text(const Headline& h) {
  std::string s;
  for (const ModelHeadline& m : h.models) {
    if (!s.empty()) s += ", ";
    s += fmt::format("{:.1f} under {}", m.total.total.magnitude_mrad_s, m.names.empty() ? "the base model" : join(m.names, " + "));
  }
  for (const ModelHeadline& m : h.covered)
    s += fmt::format("{}{:.1f} under {} ({}, covered by the sigma)", s.empty() ? "" : ", ",
                     m.total.total.magnitude_mrad_s, m.names.empty() ? "the base model" : join(m.names, " + "),
                     cover_reason_words(m.cover_reason));
  return s;
}

/// The headline (docs/diagnose.md §M): the total transverse rate at EOG, its sources, and the
/// credible models it averages.
void headline_block(std::string& out, const DiagnoseResult& r) {
  const Headline& h = r.headline;
  out += fmt::format("\nMallaunch rate at EOG: H_perp / I_T, every source (C = {:.5f}; docs/diagnose.md §M)\n", r.c_factor);
  out += fmt::format("  total |omega| = {:.2f} +- {:.2f} mrad/s; vibration-induced {:.2f} +- {:.2f} mrad/s\n",
                     h.total_rate_mrad_s, h.total_sigma_mrad_s, h.rate_mrad_s, h.rate_sigma_mrad_s);
  for (const RateSource& src : h.sources)
    out += fmt::format("    {:<18} ({:+.2f}, {:+.2f}) mrad/s, |.| = {:.2f} +- {:.2f}\n", src.name,
                       src.rate.rate_mrad_s.x(), src.rate.rate_mrad_s.y(), src.rate.magnitude_mrad_s,
                       src.rate.sigma_mrad_s);
  if (h.models.size() > 1) {
    out += fmt::format("  averaged over {} credible models (BIC within {:g} of the best; weights exp(-dBIC/2)):\n",
                       h.models.size(), kCredibleBic);
    for (const ModelHeadline& m : h.models)
      out += fmt::format("    {:<44} BIC {:9.1f}  weight {:.3f}  total {:.2f} +- {:.2f} mrad/s\n",
                         m.names.empty() ? std::string("base") : join(m.names, " + "), m.bic, m.weight,
                         m.total.total.magnitude_mrad_s, m.total.total.sigma_mrad_s);
  }
  if (!h.determined) out += fmt::format("  this record does not determine the mallaunch rate: {}\n", models_text(h));
  if (h.incomplete_model)
    out += fmt::format("  the headline comes from an incomplete model (the verdict is unexplained): its sigma is the\n"
                       "  coloured-residual one, the evidence that of n / {:.1f} samples, and a cause outside the catalog\n"
                       "  may move it further\n",
                       h.kappa);
  if (h.large_motion_corrected)
    out += fmt::format("  large motion: the closed form is off by chi-square {:.1f} at a candidate's estimate; every model above\n"
                       "  is fitted to the data less the nonlinear simulation's departure from it\n",
                       h.large_motion_chi2);
  out += fmt::format("  goal: {}\n", goal_sentence(h.goal));
}

}  // namespace

std::string step_parameters_text(const DiagnoseStep& step, const DiagnoseResult& result, const char* plus_minus,
                                 const char* none) {
  if (!step.added) return none;
  if (is_data_defect(*step.added)) return fmt::format("{} sample(s) left out", result.outliers.size());
  std::string s;
  const ExtendedFit& f = step.fit;
  for (std::size_t i = 0; i < f.params.size(); ++i) {
    if (f.params[i].effect != static_cast<int>(*step.added)) continue;
    if (!s.empty()) s += ", ";
    s += fmt::format("{} = {:.4g} {} {:.2g} {}", f.params[i].name, f.theta(static_cast<Eigen::Index>(i)), plus_minus,
                     f.sigma(static_cast<Eigen::Index>(i)), f.params[i].unit);
  }
  return s;
}

std::string verdict_sentence(const DiagnoseResult& r) {
  const std::string names = join(r.effects_found, " + ");
  const std::string alts = credible_alternatives(r);
  const double noise = r.final_step().fit.noise_mrad;
  if (r.verdict == Verdict::kComplete)
    return fmt::format("complete: no missing effect; the residual passes every test (noise {:.4f} mrad)", noise) +
           data_quality_clause(r.data_quality, false);
  if (r.verdict == Verdict::kExplained)
    return fmt::format("explained by {}{}; the residual then passes every test (noise {:.4f} mrad)", names, alts,
                       noise) +
           data_quality_clause(r.data_quality, false);
  const std::vector<std::string> parts = leftover_parts(r.unexplained);
  std::string s = "unexplained: " + (parts.empty() ? std::string("the residual is not noise") : join(parts, ", "));
  s += names.empty() ? std::string("; no catalog effect is significant") : "; named " + names + alts;
  return s + "; the final residual fails: " + join(r.unexplained.failed_checks, ", ") +
         data_quality_clause(r.data_quality, true);
}

std::string format_diagnosis(const DiagnoseResult& r, const std::string& data_path, const std::string& rocket_name,
                             double significance, const std::vector<DetectionLimit>& limits) {
  const ExtendedFit& base = r.steps.front().fit;
  std::string out = fmt::format("lever-fit diagnose: {} (rocket {}, {} samples)\n\n", data_path, rocket_name, base.n);
  out += fmt::format("Levels: selection {:g} per round, split over its candidates; verdict {:g} for its {} residual "
                     "tests together, {:.2g} each (docs/diagnose.md §V)\n\n",
                     significance, r.verdict_significance, r.checks.size(), r.check_level());
  diagnostics_block(out, "Where the base model and the data disagree", r.base_diagnostics, r.check_level());

  out += "\nForward selection (each round: the F-test at the selection level / candidates, and a lower BIC)\n";
  auto candidates_table = [&](const std::vector<CandidateTest>& tests, const std::string& title) {
    if (tests.empty()) return;
    out += fmt::format("  {}\n", title);
    out += fmt::format("    {:<18} {:>11} {:>9} {:>10} {:>10}  {}\n", "candidate", "RSS mrad^2", "F", "p", "BIC",
                       "");
    for (const auto& t : tests)
      out += fmt::format("    {:<18} {:>11.4f} {:>9.2f} {:>10.3g} {:>10.1f}  {}\n", effect_info(t.effect).name, t.rss,
                         t.f_statistic, t.p_value, t.bic, t.significant ? "significant" : "");
  };
  for (std::size_t i = 1, round = 1; i < r.steps.size(); ++i) {
    if (is_data_defect(*r.steps[i].added)) continue;
    candidates_table(r.steps[i].candidates, fmt::format("round {}: added {}", round++, effect_info(*r.steps[i].added).name));
  }
  int rounds = 0;
  for (const auto& st : r.steps) rounds += st.added && !is_data_defect(*st.added) ? 1 : 0;
  candidates_table(r.rejected, fmt::format("round {}: nothing significant, search stops", rounds + 1));

  out += "\nThe gap, step by step\n";
  out += fmt::format("  {:<4} {:<26} {:>10} {:>10} {:>9} {:>9} {:>9}  {}\n", "step", "model", "pitch rms", "yaw rms",
                     "max |r|", "white p", "BIC", "added parameters (1 sigma)");
  for (std::size_t i = 0; i < r.steps.size(); ++i) {
    const ExtendedFit& f = r.steps[i].fit;
    out += fmt::format("  {:<4} {:<26} {:>10.4f} {:>10.4f} {:>9.4f} {:>9.3g} {:>9.1f}  {}\n", i, step_name(r.steps[i]),
                       f.pitch_rms_mrad, f.yaw_rms_mrad, f.max_abs_residual_mrad, f.whiteness_p, f.bic,
                       step_parameters_text(r.steps[i], r, "+-", "-"));
  }
  out += "  (rms and max |r| in mrad)\n\n";
  diagnostics_block(out, "Residuals under the final model", r.final_diagnostics, r.check_level());
  out += fmt::format("  verdict tests (each at {:.2g}):", r.check_level());
  for (const auto& c : r.checks) out += fmt::format(" {} p = {:.3g}{}", c.name, c.p_value, c.rejected ? " REJECTED" : "");
  out += "\n\n";
  verdict_block(out, r);
  if (!r.data_quality.findings.empty()) {
    std::string clause = data_quality_clause(r.data_quality, r.verdict == Verdict::kUnexplained);
    clause.erase(0, clause.find_first_not_of("; ("));
    if (!clause.empty() && clause.back() == ')') clause.pop_back();
    out += fmt::format("  {}\n\n", clause);
    out += format_data_quality(r.data_quality);
  }
  limits_block(out, limits, r.headline);
  const ExtendedFit& last = r.final_step().fit;
  out += "\nEOG estimates under the final model\n";
  for (int j = 0; j < kNumParams; ++j)
    out += fmt::format("  {:<22} {:>10.4f} +- {:<8.3g} {}\n", last.params[static_cast<std::size_t>(j)].name,
                       last.theta(j), last.sigma(j), last.params[static_cast<std::size_t>(j)].unit);
  headline_block(out, r);
  if (!r.warnings.empty()) {
    out += "\nWarnings\n";
    for (const auto& w : r.warnings) out += "  - " + w + "\n";
  }
  return out;
}

namespace {

using ojson = nlohmann::ordered_json;

ojson windows_json(const std::vector<ResidualDiagnostics::Window>& windows) {
  ojson a = ojson::array();
  for (const auto& w : windows)
    a.push_back({{"channel", w.channel}, {"t_start_ms", w.t_start_ms}, {"t_end_ms", w.t_end_ms},
                 {"samples", w.samples}, {"max_abs_mrad", w.max_abs_mrad}});
  return a;
}

ojson outliers_json(const std::vector<OutlierSample>& v) {
  ojson a = ojson::array();
  for (const auto& o : v)
    a.push_back({{"channel", o.channel}, {"time_ms", o.time_ms}, {"residual_mrad", o.residual_mrad},
                 {"size_sigma", o.size_sigma}});
  return a;
}

ojson residual_diagnostics_json(const ResidualDiagnostics& d) {
  ojson j;
  j["noise_mrad"] = d.noise_mrad;
  j["windows"] = windows_json(d.windows);
  j["ljung_box"] = {{"q", d.ljung_box.statistic}, {"lags", d.ljung_box.dof}, {"p", d.ljung_box.p_value}};
  j["runs_test_p"] = d.runs.p_value;
  j["trend_p"] = {{"pitch", d.trend_pitch.p_value}, {"yaw", d.trend_yaw.p_value}};
  j["lines"] = ojson::array();
  for (const auto& l : d.lines)
    j["lines"].push_back({{"channel", l.channel}, {"frequency_hz", l.frequency_hz}, {"power", l.power},
                          {"false_alarm", l.false_alarm}, {"relation", l.relation}});
  j["acf"] = ojson::object();
  for (const auto& [name, a] : {std::pair{"pitch", &d.acf_pitch}, std::pair{"yaw", &d.acf_yaw}})
    j["acf"][name] = {{"rho", a->rho}, {"band", a->band}, {"confidence", a->confidence}};
  return j;
}

/// One step of the workflow: the model fitted, its parameters, residuals and candidates.
ojson step_json(const DiagnoseStep& s) {
  ojson step;
  step["model"] = s.added ? effect_info(*s.added).name : "base";
  step["f_statistic"] = s.f_statistic;
  step["p_value"] = s.p_value;
  ojson params = ojson::object();
  for (std::size_t i = 0; i < s.fit.params.size(); ++i)
    params[s.fit.params[i].name] = {{"value", s.fit.theta(static_cast<Eigen::Index>(i))},
                                    {"sigma", s.fit.sigma(static_cast<Eigen::Index>(i))},
                                    {"unit", s.fit.params[i].unit}};
  step["parameters"] = params;
  step["residuals"] = {{"pitch_rms_mrad", s.fit.pitch_rms_mrad},
                       {"yaw_rms_mrad", s.fit.yaw_rms_mrad},
                       {"max_abs_mrad", s.fit.max_abs_residual_mrad},
                       {"whiteness_p", s.fit.whiteness_p}};
  step["bic"] = s.fit.bic;
  ojson cands = ojson::array();
  for (const auto& c : s.candidates)
    cands.push_back({{"effect", effect_info(c.effect).name}, {"rss", c.rss}, {"f", c.f_statistic},
                     {"p", c.p_value}, {"bic", c.bic}, {"significant", c.significant}});
  step["candidates"] = cands;
  return step;
}

/// What remains unexplained, and what could cause it (verdict "unexplained" only).
ojson unexplained_json(const Unexplained& u) {
  ojson uj;
  uj["failed_checks"] = u.failed_checks;
  uj["lines"] = ojson::array();
  for (const auto& l : u.lines)
    uj["lines"].push_back({{"frequency_hz", l.frequency_hz}, {"channels", l.channels},
                           {"amplitude_mrad", l.amplitude_mrad}, {"false_alarm", l.false_alarm},
                           {"model_frequency", l.model_frequency}, {"relation", l.relation}});
  uj["outliers"] = outliers_json(u.outliers);
  uj["trends"] = ojson::array();
  for (const auto& t : u.trends)
    uj["trends"].push_back({{"channel", t.channel}, {"slope_mrad_s", t.slope_mrad_s}, {"p", t.p_value}});
  uj["windows"] = windows_json(u.windows);
  uj["causes"] = u.causes;
  return uj;
}

ojson value_sigma(double value, double sigma) { return {{"value", value}, {"sigma", sigma}}; }

ojson sources_json(const std::vector<RateSource>& sources) {
  ojson o = ojson::object();
  for (const RateSource& s : sources)
    o[s.name] = {{"rate_mrad_s", {s.rate.rate_mrad_s.x(), s.rate.rate_mrad_s.y()}}, {"sigma", s.rate.sigma_mrad_s}};
  return o;
}

/// The headline (docs/diagnose.md §M; docs/json-schema.md "diagnose"): the averaged rates, their
/// sources, and every credible model.
ojson headline_json(const DiagnoseResult& r) {
  const Headline& h = r.headline;
  ojson models = ojson::array();
  for (const ModelHeadline& m : h.models)
    models.push_back({{"effects", m.names},
                      {"bic", m.bic},
                      {"weight", m.weight},
                      {"rate_mrad_s", value_sigma(m.vibration.magnitude_mrad_s, m.vibration.sigma_mrad_s)},
                      {"total_rate_mrad_s", value_sigma(m.total.total.magnitude_mrad_s, m.total.total.sigma_mrad_s)},
                      {"sources", sources_json(m.total.sources)},
                      {"coloured_sigma", m.coloured}});
  const RateVector* vibration = nullptr;
  for (const RateSource& s : h.sources)
    if (s.name == "vibration") vibration = &s.rate;
  const RateVector none;
  ojson j = mallaunch_core_json({r.c_factor, vibration ? *vibration : none, h.total, h.sources, h.goal});
  j["models"] = models;
  ojson covered = ojson::array();
  for (const ModelHeadline& m : h.covered)
    covered.push_back({{"effects", m.names},
                       {"reason", cover_reason_key(m.cover_reason)},
                       {"bic", m.bic},
                       {"total_rate_mrad_s", value_sigma(m.total.total.magnitude_mrad_s, m.total.total.sigma_mrad_s)}});
  j["covered_models"] = covered;
  j["determined"] = h.determined;
  j["incomplete_model"] = h.incomplete_model;
  j["kappa"] = h.kappa;
  j["large_motion_chi2"] = h.large_motion_chi2;
  j["large_motion_corrected"] = h.large_motion_corrected;
  j["selected_effects"] = h.selected_names;
  j["selected_bic"] = std::isnan(h.selected_bic) ? ojson(nullptr) : ojson(h.selected_bic);
  return j;
}

}  // namespace

nlohmann::ordered_json diagnosis_json(const DiagnoseResult& r, const std::string& data_path,
                                      const std::string& rocket_name, double significance,
                                      const std::vector<DetectionLimit>& limits) {
  ojson j;
  j["schema"] = "lever-fit-diagnose/3";
  j["input"] = data_path;
  j["rocket"] = rocket_name;
  j["significance"] = {{"selection", significance},
                       {"verdict", r.verdict_significance},
                       {"per_check", r.check_level()}};
  j["effects_found"] = r.effects_found;
  j["base_diagnostics"] = residual_diagnostics_json(r.base_diagnostics);
  j["steps"] = ojson::array();
  for (const DiagnoseStep& s : r.steps) j["steps"].push_back(step_json(s));
  j["final_diagnostics"] = residual_diagnostics_json(r.final_diagnostics);
  j["verdict"] = verdict_name(r.verdict);
  j["checks"] = ojson::array();
  for (const auto& c : r.checks) j["checks"].push_back({{"test", c.name}, {"p", c.p_value}, {"rejected", c.rejected}});
  j["outliers"] = outliers_json(r.outliers);
  j["alternatives"] = r.alternatives;
  j["refused"] = ojson::array();
  for (const RangeRefusal& x : r.refusals)
    j["refused"].push_back({{"effect", effect_info(x.effect).name}, {"parameter", x.parameter}, {"value", x.value},
                            {"lower", x.lower}, {"upper", x.upper}, {"unit", x.unit}, {"sentence", x.sentence}});
  if (!limits.empty()) j["detection_limits"] = detection_limits_json(limits);
  j["unexplained"] = r.verdict == Verdict::kUnexplained ? unexplained_json(r.unexplained) : ojson(nullptr);
  j["mallaunch"] = headline_json(r);
  j["data_quality"] = data_quality_json(r.data_quality);
  j["data_quality_handling"] = data_quality_handling_json(r.data_quality);
  j["warnings"] = r.warnings;
  return j;
}

nlohmann::ordered_json detection_limits_json(const std::vector<DetectionLimit>& limits) {
  const auto number_or_null = [](double v) {
    return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr);
  };
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (const DetectionLimit& l : limits) {
    nlohmann::ordered_json e = {{"parameter", l.parameter}, {"unit", l.unit}, {"value", number_or_null(l.value)},
                                {"best_direction_value", number_or_null(l.best_direction_value)}};
    if (!l.note.empty()) e["note"] = l.note;
    j[l.effect_name] = e;
  }
  return j;
}

std::string cover_reason_words(CoverReason reason) {
  switch (reason) {
    case CoverReason::kUnscored: return "not scored by the simulation";
    case CoverReason::kRefused: return "an implausible value, refused";
    case CoverReason::kUnseen: return "not named, fits as well";
    case CoverReason::kLookalike: return "a look-alike, parted only by the large-motion score";
    case CoverReason::kNone: break;
  }
  return "credible";
}

std::string cover_reason_key(CoverReason reason) {
  switch (reason) {
    case CoverReason::kUnscored: return "unscored";
    case CoverReason::kRefused: return "refused";
    case CoverReason::kUnseen: return "unseen";
    case CoverReason::kLookalike: return "lookalike";
    case CoverReason::kNone: break;
  }
  return "credible";
}

}  // namespace lever
