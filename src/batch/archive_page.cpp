// The archive page of a batch (archive_page.hpp): a view of OUTDIR/results.jsonl.
#include "lever/batch/archive_page.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "lever/batch/summary.hpp"
#include "lever/errors.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/io/atomic_file.hpp"
#include "lever/report/flight.hpp"
#include "lever/report/goal_text.hpp"
#include "lever/report/html.hpp"
#include "lever/report/plot_histogram.hpp"
#include "lever/report/report.hpp"

namespace lever {

namespace {
namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;
using html::escape;
using html::number;

struct Flight {
  ojson line;
  SummaryFields row;
  std::string page;  ///< relative link to its fit page, "" when none
};

std::vector<Flight> read_results(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw InputError(file.string(), 0, 0, "cannot read the batch results (run lever-fit batch first)");
  std::vector<Flight> flights;
  std::string text;
  for (int line_no = 1; std::getline(in, text); ++line_no) {
    if (text.empty()) continue;
    Flight f;
    try {
      f.line = ojson::parse(text);
    } catch (const nlohmann::json::exception&) {
      throw InputError(file.string(), line_no, 0, "not a JSON result line");
    }
    if (!f.line.is_object()) throw InputError(file.string(), line_no, 0, "not a JSON object");
    f.row = summary_fields(f.line);
    flights.push_back(std::move(f));
  }
  return flights;
}

std::string cell(const std::optional<double>& v, const char* spec, const std::string& key) {
  if (!v) return "<td class=\"n\" data-sort=\"\"></td>";
  return fmt::format("<td class=\"n\" data-sort=\"{}\">{}</td>", *v,
                     number(*v, fmt::format(fmt::runtime(spec), *v), key));
}

std::string percentile(std::vector<double> v, double q) {
  if (v.empty()) return "–";
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(
      std::min<double>(static_cast<double>(v.size() - 1), std::floor(q * static_cast<double>(v.size() - 1) + 0.5)));
  return fmt::format("{:.1f}", v[i]);
}

void table(std::string& out, const std::vector<Flight>& flights) {
  auto it = std::back_inserter(out);
  out +=
      "<table class=\"sortable\" id=\"flights\">\n<thead><tr><th>path</th><th>flight</th><th>status</th>"
      "<th>rocket</th><th class=\"n\">samples</th><th class=\"n\">|ω′| mrad/s</th><th class=\"n\">1σ</th>"
      "<th class=\"n\">total mrad/s</th><th>goal</th><th class=\"n\">pitch RMS mrad</th>"
      "<th class=\"n\">yaw RMS mrad</th><th class=\"n\">warnings</th><th class=\"n\">data quality</th><th>error</th></tr></thead>\n<tbody>\n";
  for (std::size_t i = 0; i < flights.size(); ++i) {
    const SummaryFields& r = flights[i].row;
    const std::string k = fmt::format("results.{}.report.", i);
    const bool ok = r.status == "ok";
    const std::string path = flights[i].page.empty()
                                 ? escape(r.path)
                                 : fmt::format("<a href=\"{}\">{}</a>", escape(flights[i].page), escape(r.path));
    const std::size_t samples = r.pitch_samples.value_or(0) + r.yaw_samples.value_or(0);
    fmt::format_to(it, "<tr class=\"{}\"><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"n\">{}</td>",
                   ok ? "ok" : "failed", path, escape(r.flight), escape(r.status), escape(r.rocket),
                   ok ? std::to_string(samples) : "");
    out += cell(r.mallaunch_rate_mrad_s, "{:.1f}", k + "mallaunch.rate_mrad_s.value");
    out += cell(r.mallaunch_rate_sigma_mrad_s, "{:.1f}", k + "mallaunch.rate_mrad_s.sigma");
    out += cell(r.total_rate_mrad_s, "{:.1f}", k + "mallaunch.total_rate_mrad_s.value");
    if (r.goal_decision.empty() || !r.p_exceeds) {
      out += "<td></td>";
    } else {
      // Under --diagnose the decision is diagnose's headline's.
      const std::string gk = r.effects ? fmt::format("results.{}.diagnose.diagnosis.mallaunch.goal.", i) : k + "mallaunch.goal.";
      const GoalDecision d = r.goal_decision == "meets" ? GoalDecision::kMeets
                             : r.goal_decision == "exceeds" ? GoalDecision::kExceeds
                                                            : GoalDecision::kUndecided;
      fmt::format_to(it, "<td class=\"{}\" data-sort=\"{}\">{} (P {})</td>", decision_class(d), *r.p_exceeds,
                     decision_word(d), number(*r.p_exceeds, probability_text(*r.p_exceeds), gk + "p_exceeds"));
    }
    out += cell(r.pitch_rms_mrad, "{:.4f}", k + "residuals.pitch_rms_mrad");
    out += cell(r.yaw_rms_mrad, "{:.4f}", k + "residuals.yaw_rms_mrad");
    fmt::format_to(it, "<td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"error\">{}</td></tr>\n",
                   r.warnings ? std::to_string(*r.warnings) : "",
                   r.data_quality ? std::to_string(*r.data_quality) : "", escape(r.error));
  }
  out += "</tbody>\n</table>\n";
}

/// The fit page of a good flight, refitted from its file as the batch fitted it; written only
/// when the refit gives the stored result (else the page would show other numbers).
bool flight_page(const Flight& f, const ArchivePageOptions& o, const fs::path& file) {
  if (!f.line.contains("report") || !f.row.mallaunch_rate_mrad_s) return false;
  // The rocket as the batch chose it: --rocket, else the CSV's own line, else (a manifest's
  // cell) the source the report names.
  std::vector<std::string> rockets = {o.rocket};
  const ojson& rk = f.line.at("report").contains("rocket") ? f.line.at("report").at("rocket") : ojson();
  if (o.rocket.empty() && rk.is_object() && rk.contains("source") && rk.at("source").is_string())
    rockets.push_back(rk.at("source").get<std::string>());
  for (const std::string& rocket : rockets) {
    try {
      // The goal as the batch decided it (its row and report say which).
      FlightOptions options;
      options.goal.goal_mrad_s = f.row.goal_mrad_s;
      const ojson g = f.line.at("report").value("mallaunch", ojson::object()).value("goal", ojson::object());
      if (g.contains("confidence") && g.at("confidence").is_number()) options.goal.confidence = g.at("confidence").get<double>();
      Report r = fit_flight_file(f.row.path, rocket, options);
      if (r.mallaunch().magnitude_mrad_s != *f.row.mallaunch_rate_mrad_s) continue;
      r.context.flight = f.row.flight;
      write_file_atomically(file, fit_html(r));
      return true;
    } catch (const InputError&) {  // the file changed or went away since the run: no page
    } catch (const FitError&) {
    }
  }
  return false;
}

}  // namespace

ArchivePageStats write_archive_page(const fs::path& outdir, const ArchivePageOptions& o) {
  std::vector<Flight> flights = read_results(outdir / "results.jsonl");
  ArchivePageStats stats;
  stats.flights = flights.size();
  std::vector<double> rates;
  for (const Flight& f : flights) {
    if (f.row.status != "ok") ++stats.failed;
    if (f.row.status == "ok" && f.row.mallaunch_rate_mrad_s) rates.push_back(*f.row.mallaunch_rate_mrad_s);
  }
  if (o.per_flight) {
    const fs::path dir = o.page.parent_path() / (o.page.stem().string() + "-flights");
    fs::create_directories(dir);
    for (std::size_t i = 0; i < flights.size(); ++i) {
      if (flights[i].row.status != "ok") continue;
      const std::string name = fmt::format("{:04d}-{}.html", i + 1, fs::path(flights[i].row.path).stem().string());
      if (flight_page(flights[i], o, dir / name)) {
        flights[i].page = (fs::path(dir.filename()) / name).generic_string();
        ++stats.flight_pages;
      }
    }
  }
  std::size_t meets = 0, exceeds = 0, undecided = 0;
  for (const Flight& f : flights) {
    if (f.row.status != "ok") continue;
    if (f.row.goal_decision == "meets") ++meets;
    if (f.row.goal_decision == "exceeds") ++exceeds;
    if (f.row.goal_decision == "undecided") ++undecided;
  }
  std::string body = fmt::format("<h1>lever-fit batch: {} flights, {} failed</h1>\n", stats.flights, stats.failed);
  auto it = std::back_inserter(body);
  fmt::format_to(
      it,
      "<dl class=\"meta\"><dt>results</dt><dd>{}</dd><dt>flights</dt><dd><span data-json=\"count.flights\" "
      "data-value=\"{}\">{}</span></dd><dt>fitted</dt><dd><span data-json=\"count.ok\" data-value=\"{}\">{}</span>"
      "</dd><dt>failed</dt><dd><span data-json=\"count.failed\" data-value=\"{}\">{}</span></dd>"
      "<dt>goal decisions</dt><dd><span data-json=\"count.meets\" data-value=\"{}\">{}</span> meet, "
      "<span data-json=\"count.exceeds\" data-value=\"{}\">{}</span> exceed, "
      "<span data-json=\"count.undecided\" data-value=\"{}\">{}</span> undecided (docs/goal.md)</dd>"
      "<dt>|ω′| median, 90th percentile, max</dt>"
      "<dd>{}, {}, {} mrad/s</dd><dt>made by</dt><dd>{} (results schema lever-fit-batch/2)</dd></dl>\n",
      escape((outdir / "results.jsonl").string()), stats.flights, stats.flights, stats.flights - stats.failed,
      stats.flights - stats.failed, stats.failed, stats.failed, meets, meets, exceeds, exceeds, undecided, undecided,
      percentile(rates, 0.5), percentile(rates, 0.9), percentile(rates, 1.0), escape(html::generator()));
  if (!rates.empty()) {
    body += "<h2>Mallaunch rate of the fitted flights</h2>\n";
    body += html::figure(
        [&](const fs::path& p) {
          write_mallaunch_histogram(p, rates, fmt::format("{} flights ({} failed)", stats.flights, stats.failed));
        },
        "histogram",
        "The distribution of the vibration-induced mallaunch rate against the goal (bars beyond it in red).");
  }
  body += "<h2>Every flight</h2>\n<p class=\"small\">Click a column heading to sort by it.</p>\n";
  table(body, flights);
  write_file_atomically(o.page, html::page(fmt::format("lever-fit batch: {} flights", stats.flights), body, true));
  return stats;
}

}  // namespace lever
