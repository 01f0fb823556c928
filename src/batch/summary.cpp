// summary.csv rows from typed fields (summary.hpp; columns in docs/batch.md, "Outputs").
#include "lever/batch/summary.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>

#include <fmt/format.h>

#include "lever/report/report.hpp"

namespace lever {

using ojson = nlohmann::ordered_json;

namespace {

std::string csv_cell(std::string_view s) {
  if (s.find_first_of(",\"\n\r") == std::string_view::npos) return std::string(s);
  std::string q = "\"";
  for (const char c : s) {
    if (c == '"') q += '"';
    q += c == '\n' || c == '\r' ? ' ' : c;
  }
  return q + "\"";
}

std::string param_key(int j, const char* infix) {
  std::string unit = param_units()[static_cast<std::size_t>(j)];
  std::replace(unit.begin(), unit.end(), '/', '_');
  return param_names()[static_cast<std::size_t>(j)] + infix + unit;
}

/// What to_json writes for a double: the value when finite, else null (an empty cell).
std::optional<double> finite(double v) { return std::isfinite(v) ? std::optional<double>(v) : std::nullopt; }

void add(std::string& row, const std::optional<double>& v) {
  row += ',';
  if (v) fmt::format_to(std::back_inserter(row), "{}", *v);
}
void add(std::string& row, const std::optional<std::size_t>& v) {
  row += ',';
  if (v) fmt::format_to(std::back_inserter(row), "{}", *v);
}
void add(std::string& row, std::string_view text) {
  row += ',';
  row += csv_cell(text);
}

// --- Reading a stored line -------------------------------------------------------------------

const ojson* at(const ojson& j, std::initializer_list<const char*> keys) {
  const ojson* p = &j;
  for (const char* k : keys) {
    if (!p->is_object()) return nullptr;
    const auto it = p->find(k);
    if (it == p->end()) return nullptr;
    p = &*it;
  }
  return p;
}

std::string text_at(const ojson& j, std::initializer_list<const char*> keys) {
  const ojson* v = at(j, keys);
  return v != nullptr && v->is_string() ? v->get<std::string>() : std::string();
}

std::optional<double> double_at(const ojson& j, std::initializer_list<const char*> keys) {
  const ojson* v = at(j, keys);
  if (v == nullptr || !v->is_number()) return std::nullopt;
  return v->get<double>();
}

std::optional<std::size_t> count_at(const ojson& j, std::initializer_list<const char*> keys) {
  const ojson* v = at(j, keys);
  if (v == nullptr || !v->is_number_unsigned()) return std::nullopt;
  return v->get<std::size_t>();
}

}  // namespace

std::string summary_header() {
  std::string h = "path,flight,status,hash,rocket,pitch_samples,yaw_samples";
  for (int j = 0; j < kNumParams; ++j) {
    h += ',';
    h += param_key(j, "_");
    h += ',';
    h += param_key(j, "_sigma_");
  }
  h += ",mallaunch_rate_mrad_s,mallaunch_rate_sigma_mrad_s,total_rate_mrad_s,total_rate_sigma_mrad_s,determined,"
       "goal_mrad_s,p_exceeds,goal_decision,misalignment_rate_mrad_s,"
       "pitch_rms_mrad,yaw_rms_mrad,whiteness_p,sigma_basis,warnings,data_quality,effects_found,error";
  return h;
}

std::string summary_row(const SummaryFields& f) {
  std::string row;
  row.reserve(512);
  row += csv_cell(f.path);
  add(row, f.flight);
  add(row, f.status);
  add(row, f.hash);
  add(row, f.rocket);
  add(row, f.pitch_samples);
  add(row, f.yaw_samples);
  for (std::size_t j = 0; j < kNumParams; ++j) {
    add(row, f.value[j]);
    add(row, f.sigma[j]);
  }
  add(row, f.mallaunch_rate_mrad_s);
  add(row, f.mallaunch_rate_sigma_mrad_s);
  add(row, f.total_rate_mrad_s);
  add(row, f.total_rate_sigma_mrad_s);
  row += ',';
  if (f.determined) row += *f.determined ? "true" : "false";
  add(row, f.goal_mrad_s);
  add(row, f.p_exceeds);
  add(row, f.goal_decision);
  add(row, f.misalignment_rate_mrad_s);
  add(row, f.pitch_rms_mrad);
  add(row, f.yaw_rms_mrad);
  add(row, f.whiteness_p);
  add(row, f.sigma_basis);
  add(row, f.warnings);
  add(row, f.data_quality);
  row += ',';
  if (f.effects) {
    std::string names;
    for (const std::string& e : *f.effects) {
      if (!names.empty()) names += ';';
      names += e;
    }
    row += csv_cell(names.empty() ? "none" : names);
  }
  add(row, f.error);
  return row;
}

void set_goal_fields(SummaryFields& f, const GoalAssessment& goal) {
  f.goal_mrad_s = finite(goal.goal_mrad_s);
  f.p_exceeds = finite(goal.p_exceeds);
  f.goal_decision = std::string(to_string(goal.decision));
}

void add_report_fields(SummaryFields& f, const Report& report) {
  f.pitch_samples = report.samples.pitch.size();
  f.yaw_samples = report.samples.yaw.size();
  const Params& value = report.value();
  const Params& sigma = report.sigma();
  for (int j = 0; j < kNumParams; ++j) {
    f.value[static_cast<std::size_t>(j)] = finite(value(j));
    f.sigma[static_cast<std::size_t>(j)] = finite(sigma(j));
  }
  const Mallaunch& m = report.mallaunch();
  f.mallaunch_rate_mrad_s = finite(m.magnitude_mrad_s);
  f.mallaunch_rate_sigma_mrad_s = finite(m.sigma_mrad_s);
  f.total_rate_mrad_s = finite(m.total.total.magnitude_mrad_s);
  f.total_rate_sigma_mrad_s = finite(m.total.total.sigma_mrad_s);
  set_goal_fields(f, m.goal);
  f.misalignment_rate_mrad_s = finite(m.misalignment_mrad_s);
  // The residual statistics of the least-squares fit (the batch's method); the graphical
  // method has no whiteness test.
  if (report.least_squares) {
    const FitResult& fit = *report.least_squares;
    f.pitch_rms_mrad = finite(fit.pitch.rms_mrad);
    f.yaw_rms_mrad = finite(fit.yaw.rms_mrad);
    f.whiteness_p = finite(fit.ljung_box_p);
    f.sigma_basis = std::string(fit.sigma_basis());
  } else {
    f.sigma_basis = "graphical";
  }
  f.warnings = report.warnings.size();
  f.data_quality = report.data_quality.findings.size();
}

SummaryFields summary_fields(const ojson& r) {
  SummaryFields f;
  f.path = text_at(r, {"path"});
  f.flight = text_at(r, {"flight"});
  f.status = text_at(r, {"status"});
  f.hash = text_at(r, {"hash"});
  f.rocket = text_at(r, {"rocket"});
  f.error = text_at(r, {"error"});
  const ojson* rep = at(r, {"report"});
  if (rep != nullptr && rep->is_object()) {
    const ojson& report = *rep;
    f.pitch_samples = count_at(report, {"input", "pitch_samples"});
    f.yaw_samples = count_at(report, {"input", "yaw_samples"});
    for (int j = 0; j < kNumParams; ++j) {
      const std::string key = param_key(j, "_");
      f.value[static_cast<std::size_t>(j)] = double_at(report, {"estimates", key.c_str(), "value"});
      f.sigma[static_cast<std::size_t>(j)] = double_at(report, {"estimates", key.c_str(), "sigma"});
    }
    f.mallaunch_rate_mrad_s = double_at(report, {"mallaunch", "rate_mrad_s", "value"});
    f.mallaunch_rate_sigma_mrad_s = double_at(report, {"mallaunch", "rate_mrad_s", "sigma"});
    f.total_rate_mrad_s = double_at(report, {"mallaunch", "total_rate_mrad_s", "value"});
    f.total_rate_sigma_mrad_s = double_at(report, {"mallaunch", "total_rate_mrad_s", "sigma"});
    f.goal_mrad_s = double_at(report, {"mallaunch", "goal", "mrad_s"});
    f.p_exceeds = double_at(report, {"mallaunch", "goal", "p_exceeds"});
    f.goal_decision = text_at(report, {"mallaunch", "goal", "decision"});
    f.misalignment_rate_mrad_s = double_at(report, {"mallaunch", "misalignment_rate_mrad_s", "value"});
    f.pitch_rms_mrad = double_at(report, {"residuals", "pitch_rms_mrad"});
    f.yaw_rms_mrad = double_at(report, {"residuals", "yaw_rms_mrad"});
    f.whiteness_p = double_at(report, {"residuals", "ljung_box", "p_value"});
    f.sigma_basis = text_at(report, {"sigma_basis"});
    if (const ojson* w = at(report, {"warnings"}); w != nullptr && w->is_array()) f.warnings = w->size();
    if (const ojson* q = at(report, {"data_quality"}); q != nullptr && q->is_array()) f.data_quality = q->size();
  }
  if (const ojson* d = at(r, {"diagnose", "effects_found"}); d != nullptr && d->is_array()) {
    f.effects.emplace();
    for (const ojson& e : *d) f.effects->push_back(e.is_string() ? e.get<std::string>() : e.dump());
    // Under --diagnose the headline is diagnose's model average (docs/diagnose.md §M).
    f.total_rate_mrad_s = double_at(r, {"diagnose", "total_rate_mrad_s"});
    f.total_rate_sigma_mrad_s = double_at(r, {"diagnose", "total_rate_sigma_mrad_s"});
    if (const ojson* b = at(r, {"diagnose", "determined"}); b != nullptr && b->is_boolean()) f.determined = b->get<bool>();
    f.goal_mrad_s = double_at(r, {"diagnose", "diagnosis", "mallaunch", "goal", "mrad_s"});
    f.p_exceeds = double_at(r, {"diagnose", "diagnosis", "mallaunch", "goal", "p_exceeds"});
    f.goal_decision = text_at(r, {"diagnose", "diagnosis", "mallaunch", "goal", "decision"});
  }
  return f;
}

}  // namespace lever
