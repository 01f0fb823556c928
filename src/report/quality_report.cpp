// The views of a record's data quality (quality_report.hpp).
#include "lever/report/quality_report.hpp"

#include <fmt/format.h>

#include "lever/report/html.hpp"

namespace lever {

namespace {

std::string headline_text(const std::optional<RateVector>& r, const char* plus_minus) {
  if (!r) return "not available";
  return fmt::format("{:.2f} {} {:.2f} mrad/s", r->magnitude_mrad_s, plus_minus, r->sigma_mrad_s);
}

nlohmann::ordered_json headline_json(const std::optional<RateVector>& r) {
  if (!r) return nullptr;
  return {{"total_rate_mrad_s", r->magnitude_mrad_s}, {"sigma_mrad_s", r->sigma_mrad_s}};
}

}  // namespace

std::string format_data_quality(const DataQuality& q) {
  if (q.findings.empty()) return "";
  std::string out = "Data quality (docs/quality.md)\n";
  for (const QualityFinding& f : q.findings) {
    out += fmt::format("  {:<5} {:<17} at {:9.3f} ms, {:>4} samples: {} ({})\n", f.channel, to_string(f.kind), f.t_ms,
                       f.n, f.detail, f.effect());
  }
  if (q.handled()) {
    out += fmt::format("  handling: {} samples excluded; total rate at EOG {} with them, {} without{}\n", q.excluded,
                       headline_text(q.before, "+-"), headline_text(q.after, "+-"),
                       q.before ? "" : " (" + q.before_note + ")");
  }
  return out;
}

nlohmann::ordered_json data_quality_json(const DataQuality& q) {
  nlohmann::ordered_json a = nlohmann::ordered_json::array();
  for (const QualityFinding& f : q.findings) {
    a.push_back({{"kind", std::string(to_string(f.kind))},
                 {"channel", f.channel},
                 {"t_ms", f.t_ms},
                 {"n", f.n},
                 {"detail", f.detail},
                 {"excluded", f.excluded},
                 {"effect", f.effect()}});
  }
  return a;
}

nlohmann::ordered_json data_quality_handling_json(const DataQuality& q) {
  if (!q.handled()) return nullptr;
  nlohmann::ordered_json j = {{"excluded", q.excluded}, {"before", headline_json(q.before)}, {"after", headline_json(q.after)}};
  j["before_note"] = q.before ? nlohmann::ordered_json(nullptr) : nlohmann::ordered_json(q.before_note);
  return j;
}

std::string data_quality_html(const DataQuality& q) {
  if (q.findings.empty()) return "";
  std::string out = "<section class=\"data-quality\">\n<h2>Data quality</h2>\n<table>\n"
                    "<tr><th>channel</th><th>finding</th><th>t (ms)</th><th>samples</th><th>meaning</th><th>effect on "
                    "the fit</th></tr>\n";
  for (std::size_t i = 0; i < q.findings.size(); ++i) {
    const QualityFinding& f = q.findings[i];
    out += fmt::format("<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
                       html::escape(f.channel), html::escape(to_string(f.kind)),
                       html::number(f.t_ms, fmt::format("{:.3f}", f.t_ms), fmt::format("data_quality.{}.t_ms", i)),
                       f.n, html::escape(f.detail), html::escape(f.effect()));
  }
  out += "</table>\n";
  if (q.handled()) {
    out += fmt::format("<p>Handling: {} samples excluded; total rate at EOG {} with them, {} without.</p>\n", q.excluded,
                       html::escape(headline_text(q.before, "±")), html::escape(headline_text(q.after, "±")));
  }
  return out + "</section>\n";
}

namespace {
std::string where(const QualityFinding& f) {
  return f.channel == "both" ? std::string("the record") : fmt::format("the {} channel", f.channel);
}
}  // namespace

std::string data_quality_clause(const DataQuality& q, bool unexplained) {
  if (q.findings.empty()) return "";
  const QualityFinding& f = q.findings.front();
  if (unexplained)
    return fmt::format("; unexplained by the catalog, and the data-quality checks may account for it: {}: {}",
                       where(f), f.detail);
  if (q.handled()) return fmt::format(" (after the data-quality handling: {} samples excluded)", q.excluded);
  return fmt::format("; data quality: {}: {}", where(f), f.detail);
}

}  // namespace lever
