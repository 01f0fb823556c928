// The page of a fit (report/html.hpp, docs/html.md): the views of one Report, with the
// numbers of its --json view shown with the rounding of its table (report_table.cpp).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <string>
#include <vector>

#include "lever/estimation/stats.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/html.hpp"
#include "lever/report/plot.hpp"
#include "lever/report/whiteness_text.hpp"
#include "lever/report/quality_report.hpp"

namespace lever {

namespace {
using html::escape;
using html::number;

const std::array<const char*, kNumParams> kSymbols = {"Θ<sub>n0</sub>",     "Ψ<sub>n0</sub>", "dΘ<sub>n0</sub>/dt",
                                                      "dΨ<sub>n0</sub>/dt", "α<sub>y</sub>",  "α<sub>z</sub>"};

/// The JSON key of parameter j ("theta_n0_mrad", report_json.cpp).
std::string json_key(int j) {
  std::string unit = param_units()[static_cast<std::size_t>(j)];
  std::replace(unit.begin(), unit.end(), '/', '_');
  return param_names()[static_cast<std::size_t>(j)] + "_" + unit;
}

bool is_rate(int j) { return j == kThetaRateN0 || j == kPsiRateN0; }
// The table's rounding (report_table.cpp fmt_value / fmt_sigma).
std::string shown_value(double v, int j) { return is_rate(j) ? fmt::format("{:.1f}", v) : fmt::format("{:.4f}", v); }
std::string shown_sigma(double v, int j) { return is_rate(j) ? fmt::format("{:.2f}", v) : fmt::format("{:.4f}", v); }

/// The median spacing of a channel's instants as a rate, "-" without two samples.
std::string sampling_text(const ChannelSamples& ch) {
  if (ch.t_s.size() < 2) return fmt::format("{} samples", ch.size());
  std::vector<double> dt;
  for (std::size_t i = 1; i < ch.t_s.size(); ++i) dt.push_back(ch.t_s[i] - ch.t_s[i - 1]);
  std::nth_element(dt.begin(), dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2), dt.end());
  const double median = dt[dt.size() / 2];
  return fmt::format("{} samples over {:.1f} .. {:.1f} ms, median interval {:.3g} ms ({:.4g} Hz)", ch.size(),
                     ch.t_s.front() * 1e3, ch.t_s.back() * 1e3, median * 1e3, median > 0 ? 1.0 / median : 0.0);
}

void provenance(std::string& out, const Report& report) {
  const ReportContext& c = report.context;
  auto it = std::back_inserter(out);
  out += "<h2>Flight and provenance</h2>\n<dl class=\"meta\">\n";
  fmt::format_to(it, "<dt>file</dt><dd>{}</dd>\n", escape(c.input_path));
  if (!c.flight.empty()) fmt::format_to(it, "<dt>flight</dt><dd>{}</dd>\n", escape(c.flight));
  fmt::format_to(it, "<dt>rocket</dt><dd>{} ({})</dd>\n", escape(report.model->rocket().name), escape(c.rocket_source));
  fmt::format_to(it, "<dt>pitch</dt><dd>{}</dd>\n<dt>yaw</dt><dd>{}</dd>\n", sampling_text(report.samples.pitch),
                 sampling_text(report.samples.yaw));
  fmt::format_to(it, "<dt>t<sub>eog</sub></dt><dd>{} ms; window {}</dd>\n", c.t_eog_ms,
                 c.t_max_ms ? fmt::format("t − t<sub>eog</sub> ≤ {} ms", *c.t_max_ms) : std::string("whole record"));
  fmt::format_to(it, "<dt>method</dt><dd>{}, loss {}</dd>\n", to_string(c.method), escape(c.loss.str()));
  fmt::format_to(it, "<dt>made by</dt><dd>{} (JSON schema lever-fit/3)</dd>\n</dl>\n", escape(html::generator()));
}

void headline(std::string& out, const Mallaunch& m, const std::string& key) {
  auto it = std::back_inserter(out);
  fmt::format_to(it, "<p class=\"headline\">Vibration-induced mallaunch rate |ω′| = {} ± {} mrad/s; {}</p>\n",
                 number(m.magnitude_mrad_s, fmt::format("{:.1f}", m.magnitude_mrad_s), key + ".rate_mrad_s.value"),
                 number(m.sigma_mrad_s, fmt::format("{:.1f}", m.sigma_mrad_s), key + ".rate_mrad_s.sigma"),
                 html::goal(m.goal, key + ".goal"));
}

void mallaunch_block(std::string& out, const Mallaunch& m, const std::string& key, const char* label) {
  auto it = std::back_inserter(out);
  fmt::format_to(it, "<h2>Mallaunch rate{}</h2>\n", label);
  headline(out, m, key);
  out +=
      "<table>\n<tr><th>source</th><th class=\"n\">ω′<sub>20</sub> (pitch) mrad/s</th><th class=\"n\">ω′<sub>30</sub> "
      "(yaw) mrad/s</th><th class=\"n\">|.| ± 1σ mrad/s</th></tr>\n";
  for (std::size_t i = 0; i < m.total.sources.size(); ++i) {
    const RateSource& s = m.total.sources[i];
    const std::string k = key + ".sources." + s.name;
    fmt::format_to(
        it, "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{:.1f} ± {}</td></tr>\n",
        escape(s.name),
        number(s.rate.rate_mrad_s.x(), fmt::format("{:.1f}", s.rate.rate_mrad_s.x()), k + ".rate_mrad_s.0"),
        number(s.rate.rate_mrad_s.y(), fmt::format("{:.1f}", s.rate.rate_mrad_s.y()), k + ".rate_mrad_s.1"),
        s.rate.magnitude_mrad_s, number(s.rate.sigma_mrad_s, fmt::format("{:.1f}", s.rate.sigma_mrad_s), k + ".sigma"));
  }
  fmt::format_to(it,
                 "<tr><td><b>total</b></td><td class=\"n\">{:.1f} ± {:.1f}</td><td class=\"n\">{:.1f} ± {:.1f}</td>"
                 "<td class=\"n\">{} ± {:.1f}</td></tr>\n</table>\n",
                 m.rate_pitch_mrad_s, m.sigma_pitch_mrad_s, m.rate_yaw_mrad_s, m.sigma_yaw_mrad_s,
                 number(m.total.total.magnitude_mrad_s, fmt::format("{:.1f}", m.total.total.magnitude_mrad_s),
                        key + ".total_rate_mrad_s.value"),
                 m.total.total.sigma_mrad_s);
  fmt::format_to(it,
                 "<p class=\"small\">C<sub>H</sub> = {:.5f} (momentum at EOG; precession share {:.5f}, the paper's "
                 "printed formula {:.4f}). For context, the misalignment alone: mean rate {:.1f} ± {:.1f} mrad/s "
                 "(pitch {:+.1f}, yaw {:+.1f}).</p>\n",
                 m.c_factor, m.precession_share, m.c_factor_paper, m.misalignment_mrad_s,
                 m.misalignment_sigma_mrad_s, m.misalignment_pitch_mrad_s, m.misalignment_yaw_mrad_s);
}

/// The estimates table; `prefix` is the JSON path of its "estimates" object.
void estimates_table(std::string& out, const Params& value, const Params& sigma,
                     const std::array<bool, kNumParams>& fixed, double factor, const std::string& prefix,
                     const std::string& title) {
  auto it = std::back_inserter(out);
  fmt::format_to(it, "<h2>{}</h2>\n", escape(title));
  fmt::format_to(it, "<p class=\"small\">95% interval = estimate ± {:.3f} σ</p>\n", factor);
  out +=
      "<table>\n<tr><th>symbol</th><th>name</th><th>unit</th><th class=\"n\">estimate</th><th class=\"n\">1σ</th>"
      "<th class=\"n\">95% interval</th></tr>\n";
  for (int j = 0; j < kNumParams; ++j) {
    const auto js = static_cast<std::size_t>(j);
    const std::string k = prefix + "." + json_key(j);
    const double h = factor * sigma(j);
    fmt::format_to(it, "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"n\">{}</td>", kSymbols[js],
                   escape(param_names()[js]), escape(param_units()[js]),
                   number(value(j), shown_value(value(j), j), k + ".value"));
    if (fixed[js]) {
      out += "<td class=\"n\">fixed</td><td></td></tr>\n";
      continue;
    }
    fmt::format_to(it, "<td class=\"n\">{}</td><td class=\"n\">[{}, {}]</td></tr>\n",
                   number(sigma(j), shown_sigma(sigma(j), j), k + ".sigma"),
                   number(value(j) - h, shown_value(value(j) - h, j), k + ".ci95.0"),
                   number(value(j) + h, shown_value(value(j) + h, j), k + ".ci95.1"));
  }
  out += "</table>\n";
}

void residuals_table(std::string& out, const FitResult& f) {
  auto it = std::back_inserter(out);
  out +=
      "<h2>Residuals (data minus model)</h2>\n<table>\n<tr><th>channel</th><th class=\"n\">samples</th>"
      "<th class=\"n\">RMS mrad</th><th class=\"n\">noise mrad</th><th>source</th><th class=\"n\">Ljung-Box "
      "Q</th></tr>\n";
  for (const auto* ch : {&f.pitch, &f.yaw}) {
    const std::string name = ch == &f.pitch ? "pitch" : "yaw";
    if (ch->n == 0) {
      fmt::format_to(it, "<tr><td>{}</td><td class=\"n\">0</td><td></td><td></td><td></td><td></td></tr>\n", name);
      continue;
    }
    fmt::format_to(it,
                   "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td>{}</td>"
                   "<td class=\"n\">{:.2f}</td></tr>\n",
                   name, ch->n,
                   number(ch->rms_mrad, fmt::format("{:.4f}", ch->rms_mrad), "residuals." + name + ".rms_mrad"),
                   number(ch->noise_mrad, fmt::format("{:.4f}", ch->noise_mrad), "residuals." + name + ".noise_mrad"),
                   to_string(ch->noise_source), ch->ljung_box_q);
  }
  out += "</table>\n";
  fmt::format_to(
      it,
      "<p class=\"small\">χ² = {:.2f} for {} dof (variance factor {:.3f}); whiteness: {}; headline σ: {}</p>\n",
      f.chi2, f.dof, f.variance_factor,
      escape(whiteness_text(f.ljung_box_q, f.ljung_box_dof, f.ljung_box_p, f.whiteness_level)), escape(f.sigma_basis()));
}

/// The held-out prediction check (estimation/validation.hpp).
void validation_block(std::string& out, const Validation& v) {
  fmt::format_to(std::back_inserter(out),
                 "<h2>Held-out prediction</h2>\n<p>Fitted to t − t<sub>eog</sub> &lt; {} ms, the {} samples from there "
                 "on predicted: RMS {} mrad = {} × the noise {} mrad (a correct model: {:.2f} on average, the noise "
                 "with the estimate's propagated uncertainty).</p>\n",
                 number(v.after_ms, fmt::format("{:g}", v.after_ms), "validation.after_ms"), v.n,
                 number(v.rms_mrad, fmt::format("{:.4f}", v.rms_mrad), "validation.rms_mrad"),
                 number(v.ratio, fmt::format("{:.2f}", v.ratio), "validation.ratio"),
                 number(v.noise_mrad, fmt::format("{:.4f}", v.noise_mrad), "validation.noise_mrad"), v.expected_ratio);
}

std::string fit_title(const Report& report) {
  const ReportContext& c = report.context;
  return fmt::format("{} — {}{}", report.model->rocket().name, c.input_path,
                     c.flight.empty() ? "" : " (flight " + c.flight + ")");
}

}  // namespace

std::string fit_html_fragment(const Report& report) {
  std::string body = fmt::format("<h1>lever-fit report: {}</h1>\n", escape(fit_title(report)));
  headline(body, report.mallaunch(), "mallaunch");
  provenance(body, report);
  if (report.least_squares) {
    const FitResult& f = *report.least_squares;
    estimates_table(body, f.value, f.sigma, f.fixed, f.interval_factor, "estimates",
                    fmt::format("Estimates, least squares (1σ: {})", f.sigma_basis()));
  } else {
    const GraphicalResult& g = *report.graphical;
    estimates_table(body, g.value, g.sigma, g.fixed, stats::kNormal95, "estimates", "Estimates, graphical method");
  }
  if (report.least_squares && report.graphical) {
    const GraphicalResult& g = *report.graphical;
    estimates_table(body, g.value, g.sigma, g.fixed, stats::kNormal95, "graphical.estimates",
                    "Estimates, graphical method (for comparison)");
  }
  mallaunch_block(body, report.mallaunch(), "mallaunch", report.least_squares ? " (least squares)" : " (graphical)");
  if (report.least_squares && report.graphical)
    mallaunch_block(body, *report.graphical_mallaunch, "graphical.mallaunch", " (graphical method)");
  if (report.least_squares) residuals_table(body, *report.least_squares);
  if (report.validation) validation_block(body, *report.validation);
  body += data_quality_html(report.data_quality);
  body += "<h2>Warnings</h2>\n";
  if (report.warnings.empty()) {
    body += "<p>none</p>\n";
  } else {
    body += "<ul class=\"warnings\">\n";
    for (const std::string& w : report.warnings) body += "<li>" + escape(w) + "</li>\n";
    body += "</ul>\n";
  }
  body += "<h2>Data, model and residuals</h2>\n";
  body +=
      html::figure([&](const std::filesystem::path& p) { write_plot(p, report); }, "fit",
                   "Nose pitch and yaw after end-of-guidance with the fitted two-body model (top), the residuals "
                   "with the ±1σ noise band, and their autocorrelation with the band a white sequence's lags stay "
                   "inside with probability 0.95 (bottom), per channel.");
  return body;
}

std::string fit_html(const Report& report) { return html::page("lever-fit: " + fit_title(report), fit_html_fragment(report)); }

}  // namespace lever
