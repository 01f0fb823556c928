// The page of a diagnosis (report/html.hpp, docs/html.md): the views of one DiagnoseResult,
// the numbers of its --json view (diagnosis_json) with the rounding of its text report.
#include <fmt/format.h>

#include <cmath>
#include <iterator>
#include <string>
#include <vector>

#include "lever/estimation/mallaunch.hpp"
#include "lever/report/diagnosis_report.hpp"
#include "lever/report/html.hpp"
#include "lever/report/quality_report.hpp"

namespace lever {

namespace {
using html::escape;
using html::number;

std::string join(const std::vector<std::string>& v, const char* sep) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : sep) + x;
  return s;
}

void steps_table(std::string& out, const DiagnoseResult& r) {
  auto it = std::back_inserter(out);
  out +=
      "<h2>The gap, step by step</h2>\n<table>\n<tr><th class=\"n\">step</th><th>effect added</th>"
      "<th class=\"n\">F</th><th class=\"n\">p</th><th class=\"n\">BIC</th><th class=\"n\">pitch RMS mrad</th>"
      "<th class=\"n\">yaw RMS mrad</th><th class=\"n\">max |r| mrad</th><th class=\"n\">white p</th>"
      "<th>added parameters (1σ)</th></tr>\n";
  for (std::size_t i = 0; i < r.steps.size(); ++i) {
    const DiagnoseStep& s = r.steps[i];
    const ExtendedFit& f = s.fit;
    const std::string k = fmt::format("steps.{}", i);
    fmt::format_to(it, "<tr><td class=\"n\">{}</td><td>{}</td>", i,
                   s.added ? escape(effect_info(*s.added).name) : std::string("base two-body model"));
    if (s.added)
      fmt::format_to(it, "<td class=\"n\">{}</td><td class=\"n\">{}</td>",
                     number(s.f_statistic, fmt::format("{:.2f}", s.f_statistic), k + ".f_statistic"),
                     number(s.p_value, fmt::format("{:.3g}", s.p_value), k + ".p_value"));
    else
      out += "<td class=\"n\">–</td><td class=\"n\">–</td>";
    fmt::format_to(it,
                   "<td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{:.4f}</td>"
                   "<td class=\"n\">{:.3g}</td><td>{}</td></tr>\n",
                   number(f.bic, fmt::format("{:.1f}", f.bic), k + ".bic"),
                   number(f.pitch_rms_mrad, fmt::format("{:.4f}", f.pitch_rms_mrad), k + ".residuals.pitch_rms_mrad"),
                   number(f.yaw_rms_mrad, fmt::format("{:.4f}", f.yaw_rms_mrad), k + ".residuals.yaw_rms_mrad"),
                   f.max_abs_residual_mrad, f.whiteness_p, escape(step_parameters_text(s, r, "±", "–")));
  }
  out += "</table>\n";
}

void unexplained_block(std::string& out, const DiagnoseResult& r) {
  auto it = std::back_inserter(out);
  out += "<h2>What is unexplained</h2>\n";
  if (r.verdict != Verdict::kUnexplained) {
    out += "<p>nothing: the final residual passes every test.</p>\n";
    return;
  }
  const Unexplained& u = r.unexplained;
  fmt::format_to(it, "<p>The final residual fails: {}.</p>\n", escape(join(u.failed_checks, ", ")));
  if (!u.lines.empty()) {
    out +=
        "<table>\n<tr><th class=\"n\">line Hz</th><th>channels</th><th class=\"n\">amplitude mrad</th>"
        "<th class=\"n\">false alarm</th><th>relation</th></tr>\n";
    for (std::size_t i = 0; i < u.lines.size(); ++i) {
      const LeftoverLine& l = u.lines[i];
      fmt::format_to(it,
                     "<tr><td class=\"n\">{}</td><td>{}</td><td class=\"n\">{:.3f}</td><td "
                     "class=\"n\">{:.2g}</td><td>{}</td></tr>\n",
                     number(l.frequency_hz, fmt::format("{:.2f}", l.frequency_hz),
                            fmt::format("unexplained.lines.{}.frequency_hz", i)),
                     escape(join(l.channels, " and ")), l.amplitude_mrad, l.false_alarm,
                     l.model_frequency ? "at a model frequency: " + escape(l.relation)
                                       : std::string("unrelated to every model frequency"));
    }
    out += "</table>\n";
  }
  // A strong line leaves hundreds of short stretches beyond 3 sigma: the first few, then their count
  // (the JSON has every one).
  constexpr std::size_t kListed = 8;
  out += "<ul>\n";
  for (std::size_t i = 0; i < u.outliers.size() && i < kListed; ++i)
    fmt::format_to(it, "<li>outlier {} at {:.2f} ms: residual {:+.3f} mrad, {:.1f} σ</li>\n",
                   escape(u.outliers[i].channel), u.outliers[i].time_ms, u.outliers[i].residual_mrad,
                   u.outliers[i].size_sigma);
  if (u.outliers.size() > kListed) fmt::format_to(it, "<li>… and {} more outliers</li>\n", u.outliers.size() - kListed);
  for (const auto& t : u.trends)
    fmt::format_to(it, "<li>trend in {}: {:+.4g} mrad/s (p = {:.2g})</li>\n", escape(t.channel), t.slope_mrad_s,
                   t.p_value);
  for (std::size_t i = 0; i < u.windows.size() && i < kListed; ++i)
    fmt::format_to(it, "<li>{} beyond 3σ from {:.2f} to {:.2f} ms ({} samples, max |r| {:.3f} mrad)</li>\n",
                   escape(u.windows[i].channel), u.windows[i].t_start_ms, u.windows[i].t_end_ms, u.windows[i].samples,
                   u.windows[i].max_abs_mrad);
  if (u.windows.size() > kListed)
    fmt::format_to(it, "<li>… and {} more stretches beyond 3σ</li>\n", u.windows.size() - kListed);
  out += "</ul>\n<p>Plausible causes outside the catalog:</p>\n<ul>\n";
  for (const auto& c : u.causes) out += "<li>" + escape(c) + "</li>\n";
  out += "</ul>\n";
}

void headline_block(std::string& out, const DiagnoseResult& r) {
  const Headline& h = r.headline;
  auto it = std::back_inserter(out);
  out += "<h2>Mallaunch rate at EOG</h2>\n";
  fmt::format_to(
      it,
      "<p class=\"headline\">total |ω| = {} ± {} mrad/s (every source); vibration-induced {} ± {} mrad/s; {}</p>\n",
      number(h.total_rate_mrad_s, fmt::format("{:.2f}", h.total_rate_mrad_s), "mallaunch.total_rate_mrad_s.value"),
      number(h.total_sigma_mrad_s, fmt::format("{:.2f}", h.total_sigma_mrad_s), "mallaunch.total_rate_mrad_s.sigma"),
      number(h.rate_mrad_s, fmt::format("{:.2f}", h.rate_mrad_s), "mallaunch.rate_mrad_s.value"),
      number(h.rate_sigma_mrad_s, fmt::format("{:.2f}", h.rate_sigma_mrad_s), "mallaunch.rate_mrad_s.sigma"),
      html::goal(h.goal, "mallaunch.goal"));
  out +=
      "<table>\n<tr><th>source</th><th class=\"n\">pitch mrad/s</th><th class=\"n\">yaw mrad/s</th>"
      "<th class=\"n\">|.| ± 1σ mrad/s</th></tr>\n";
  for (const RateSource& s : h.sources)
    fmt::format_to(it,
                   "<tr><td>{}</td><td class=\"n\">{:+.2f}</td><td class=\"n\">{:+.2f}</td><td class=\"n\">{:.2f} ± "
                   "{:.2f}</td></tr>\n",
                   escape(s.name), s.rate.rate_mrad_s.x(), s.rate.rate_mrad_s.y(), s.rate.magnitude_mrad_s,
                   s.rate.sigma_mrad_s);
  out += "</table>\n";
  if (h.models.size() > 1) {
    fmt::format_to(
        it,
        "<p>Averaged over {} credible models (BIC within {:g} of the best):</p>\n<table>\n"
        "<tr><th>model</th><th class=\"n\">BIC</th><th class=\"n\">weight</th><th class=\"n\">total mrad/s</th></tr>\n",
        h.models.size(), kCredibleBic);
    for (const ModelHeadline& m : h.models)
      fmt::format_to(it,
                     "<tr><td>{}</td><td class=\"n\">{:.1f}</td><td class=\"n\">{:.3f}</td><td class=\"n\">{:.2f} ± "
                     "{:.2f}</td></tr>\n",
                     m.names.empty() ? std::string("base") : escape(join(m.names, " + ")), m.bic, m.weight,
                     m.total.total.magnitude_mrad_s, m.total.total.sigma_mrad_s);
    out += "</table>\n";
  }
  if (!h.covered.empty()) {
    out += "<p>The σ also reaches these readings, none of them credible (docs/diagnose.md §M):</p>\n<ul>\n";
    for (const ModelHeadline& m : h.covered)
      fmt::format_to(it, "<li>{:.2f} ± {:.2f} mrad/s under {} ({})</li>\n", m.total.total.magnitude_mrad_s,
                     m.total.total.sigma_mrad_s, m.names.empty() ? std::string("the base model") : escape(join(m.names, " + ")),
                     escape(cover_reason_words(m.cover_reason)));
    out += "</ul>\n";
  }
  if (!h.determined)
    out +=
        "<p class=\"exceeds\">This record does not determine the mallaunch rate (the credible models, or the readings "
        "its σ reaches, disagree).</p>\n";
  if (h.incomplete_model)
    out +=
        "<p class=\"small\">The headline comes from an incomplete model (the verdict is unexplained): its σ is the "
        "coloured-residual one, and a cause outside the catalog may move it further.</p>\n";
}

}  // namespace

std::string html::limits_table(const std::vector<DetectionLimit>& limits, std::string_view key) {
  std::string out =
      "<table>\n<tr><th>effect</th><th>parameter</th><th class=\"n\">not seen below</th><th>unit</th>"
      "<th>note</th></tr>\n";
  auto it = std::back_inserter(out);
  for (const DetectionLimit& l : limits) {
    if (std::isnan(l.value)) continue;  // no parameter to size (a data defect)
    const std::string k = fmt::format("{}.{}.value", key, l.effect_name);
    fmt::format_to(
        it, "<tr><td>{}</td><td>{}</td><td class=\"n\">{}</td><td>{}</td><td>{}</td></tr>\n", escape(l.effect_name),
        escape(l.parameter),
        std::isinf(l.value) ? std::string("not detectable") : number(l.value, fmt::format("{:.3g}", l.value), k),
        escape(l.unit == "1" ? "factor" : l.unit), escape(l.note));
  }
  return out + "</table>\n";
}

std::string diagnosis_html_fragment(const DiagnoseResult& r, const Rocket& rocket, const FitSamples& record,
                                    const std::string& data_path, double significance,
                                    const std::vector<DetectionLimit>& limits) {
  const std::string verdict = verdict_name(r.verdict);
  std::string body = fmt::format("<h1>lever-fit diagnose: {} — {}</h1>\n", escape(rocket.name), escape(data_path));
  body += fmt::format("<p class=\"verdict {}\" data-json=\"verdict\" data-text=\"{}\"><b>Verdict:</b> {}</p>\n",
                      verdict, verdict, escape(verdict_sentence(r)));
  auto it = std::back_inserter(body);
  fmt::format_to(
      it,
      "<dl class=\"meta\"><dt>file</dt><dd>{}</dd><dt>rocket</dt><dd>{}</dd><dt>samples</dt><dd>{}</dd>"
      "<dt>levels</dt><dd>selection {:g} per round; verdict {:g} for its {} tests together ({:.2g} each)</dd>"
      "<dt>made by</dt><dd>{} (JSON schema lever-fit-diagnose/3)</dd></dl>\n",
      escape(data_path), escape(rocket.name), r.steps.front().fit.n, significance, r.verdict_significance,
      r.checks.size(), r.check_level(), escape(html::generator()));
  headline_block(body, r);
  body += data_quality_html(r.data_quality);
  if (!r.warnings.empty()) {
    body += "<h2>Warnings</h2>\n<ul class=\"warnings\">\n";
    for (const std::string& w : r.warnings) body += "<li>" + escape(w) + "</li>\n";
    body += "</ul>\n";
  }
  body += "<h2>Residuals before and after</h2>\n";
  body +=
      html::figure([&](const std::filesystem::path& p) { write_diagnosis_plot(p, rocket, record, r); }, "diagnose",
                   "Data with the base and final models, the residuals of both, their autocorrelation with the 95% "
                   "band of a white sequence, and the residual spectrum before and after with every unexplained line "
                   "and model frequency marked.");
  steps_table(body, r);
  body += "<h2>Look-alikes</h2>\n";
  if (r.alternatives.empty()) {
    body += "<p>none: no other effect set of the same size explains the record as well.</p>\n";
  } else {
    body += fmt::format("<p>{}", escape(join(r.effects_found, " + ")));
    for (const auto& a : r.alternatives) body += ", or equally " + escape(join(a, " + "));
    body += ": this record cannot tell them apart (BIC within 2).</p>\n";
  }
  unexplained_block(body, r);
  body += "<h2>Verdict tests</h2>\n<table>\n<tr><th>test</th><th class=\"n\">p</th><th>result</th></tr>\n";
  for (const auto& c : r.checks)
    fmt::format_to(it, "<tr><td>{}</td><td class=\"n\">{:.3g}</td><td>{}</td></tr>\n", escape(c.name), c.p_value,
                   c.rejected ? "<span class=\"exceeds\">rejected</span>" : "passed");
  body += "</table>\n";
  if (!limits.empty()) {
    body += "<h2>Detection limits: what this record could not have seen</h2>\n";
    body += "<p class=\"small\">90% power at the selection's level (docs/plan.md)</p>\n";
    body += html::limits_table(limits, "detection_limits");
  }
  return body;
}

std::string diagnosis_html(const DiagnoseResult& r, const Rocket& rocket, const FitSamples& record,
                           const std::string& data_path, double significance,
                           const std::vector<DetectionLimit>& limits) {
  return html::page("lever-fit diagnose: " + data_path,
                    diagnosis_html_fragment(r, rocket, record, data_path, significance, limits));
}

}  // namespace lever
