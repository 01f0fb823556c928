// One flight of a batch (detail/flight.hpp): read once, fitted through the typed API
// (report/flight.hpp), printed by the report's own JSON view and the typed summary row.
#include "lever/batch/detail/flight.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "lever/batch/batch.hpp"
#include "lever/batch/detail/store.hpp"
#include "lever/batch/summary.hpp"
#include "lever/error_status.hpp"
#include "lever/estimation/detection.hpp"
#include "lever/estimation/discrepancy.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/model/rocket_fingerprint.hpp"
#include "lever/report/diagnosis_report.hpp"
#include "lever/report/flight.hpp"
#include "lever/report/report.hpp"
#include "lever/report/report_json.hpp"

namespace lever::detail {

using ojson = nlohmann::ordered_json;

namespace {

constexpr auto kDumpReplace = ojson::error_handler_t::replace;

ojson num(double v) { return std::isfinite(v) ? ojson(v) : ojson(nullptr); }

/// A flight's error as `lever-fit FILE` reports it: status and one line (no program prefix).
struct FlightError {
  int status = kExitOk;
  std::string message;
};

FlightError classify(const std::string& path) {
  const ErrorExit e = classify_current_exception(path);
  std::string line = e.message;
  std::replace(line.begin(), line.end(), '\n', ' ');
  return {e.status, std::move(line)};
}

/// `s` as a JSON string, the bytes nlohmann's dump writes (printable ASCII is written as is;
/// anything else, rare in paths and messages, through nlohmann itself).
void append_json_string(std::string& out, std::string_view s) {
  const bool plain = std::all_of(s.begin(), s.end(), [](char c) { return c >= 0x20 && c < 0x7f && c != '"' && c != '\\'; });
  if (!plain) {
    out += ojson(std::string(s)).dump(-1, ' ', false, kDumpReplace);
    return;
  }
  out += '"';
  out += s;
  out += '"';
}

void append_key(std::string& out, std::string_view key) {
  out += out.empty() ? "{\"" : ",\"";
  out += key;
  out += "\":";
}

/// The fields of a result line before its report (JSON text, the object left open), and the
/// row's matching cells.
std::string result_head(const BatchFlight& f, const std::string& label, const LoadedFlight& in, std::uint64_t settings,
                        const FlightError& error, SummaryFields& row) {
  const std::string hash = in.bytes ? hash_string(fnv1a64(*in.bytes)) : std::string();
  const bool ok = error.status == kExitOk;
  row.path = f.path;
  row.flight = label;
  row.status = ok ? "ok" : "error";
  row.hash = hash;
  row.rocket = in.rocket_ref;
  row.error = ok ? std::string() : error.message;
  std::string j;
  j.reserve(256 + f.path.size() + f.rel.size() + in.rocket_ref.size() + error.message.size());
  append_key(j, "schema");
  append_json_string(j, kBatchSchema);
  append_key(j, "path");
  append_json_string(j, f.path);
  append_key(j, "rel");
  append_json_string(j, f.rel);
  append_key(j, "flight");
  append_json_string(j, label);
  append_key(j, "hash");
  if (in.bytes) {
    append_json_string(j, hash);
  } else {
    j += "null";
  }
  append_key(j, "settings");
  append_json_string(j, hash_string(settings));
  append_key(j, "rocket");
  append_json_string(j, in.rocket_ref);
  append_key(j, "status");
  append_json_string(j, row.status);
  append_key(j, "exit_status");
  j += std::to_string(error.status);
  append_key(j, "error");
  if (ok) {
    j += "null";
  } else {
    append_json_string(j, error.message);
  }
  return j;
}

/// `head` + report (compact JSON text, or "null") + diagnosis, and the row.
FlightOutcome finish(std::string head, const std::string& report_text, const ojson& diag, const SummaryFields& row) {
  FlightOutcome o;
  o.ok = row.status == "ok";
  if (!o.ok) o.error = row.error;
  o.line = std::move(head);
  o.line.reserve(o.line.size() + report_text.size() + 32);
  o.line += ",\"report\":";
  o.line += report_text;
  o.line += ",\"diagnose\":";
  if (diag.is_null()) {
    o.line += "null";
  } else {
    o.line += diag.dump(-1, ' ', false, kDumpReplace);
  }
  o.line += '}';
  o.row = summary_row(row);
  return o;
}

/// The discrepancy workflow (docs/diagnose.md) for a fitted flight: the summary fields batch
/// has always written, the verdict, and under "diagnosis" the very object `lever-fit diagnose
/// FILE --json` prints (detection limits included).
ojson diagnose_json(const BatchFlight& f, const LeverRecord& record, const Rocket& rocket, const GoalSpec& goal,
                    SummaryFields& row) {
  DiagnoseOptions options;
  options.goal = goal;
  const DiagnoseResult d = diagnose_flight(record, rocket, options);
  const std::vector<DetectionLimit> limits = detection_limits_after(rocket, d.samples_used, d, options);
  const ExtendedFit& base = d.steps.front().fit;
  const ExtendedFit& last = d.final_step().fit;
  row.effects = d.effects_found;
  const Headline& h = d.headline;
  const auto finite = [](double v) { return std::isfinite(v) ? std::optional<double>(v) : std::nullopt; };
  row.total_rate_mrad_s = finite(h.total_rate_mrad_s);
  row.total_rate_sigma_mrad_s = finite(h.total_sigma_mrad_s);
  row.determined = h.determined;
  set_goal_fields(row, h.goal);
  return ojson{{"effects_found", d.effects_found},
               {"verdict", verdict_name(d.verdict)},
               {"vibration_rate_mrad_s", num(h.rate_mrad_s)},
               {"vibration_rate_sigma_mrad_s", num(h.rate_sigma_mrad_s)},
               {"total_rate_mrad_s", num(h.total_rate_mrad_s)},
               {"total_rate_sigma_mrad_s", num(h.total_sigma_mrad_s)},
               {"determined", h.determined},
               {"base_whiteness_p", num(base.whiteness_p)},
               {"final_whiteness_p", num(last.whiteness_p)},
               {"base_noise_mrad", num(base.noise_mrad)},
               {"final_noise_mrad", num(last.noise_mrad)},
               {"diagnosis", diagnosis_json(d, f.path, rocket.name, options.significance, limits)}};
}

}  // namespace

LoadedFlight load_flight(const BatchFlight& f, const std::string& rocket_arg) {
  LoadedFlight in;
  in.bytes = try_read_whole_file(f.path);
  try {
    // An unreadable file: the reader's own message (is a folder, no permission, ...).
    ReadOptions read;
    read.keep_unordered_times = true;  // the data-quality checks report and handle them
    in.record = in.bytes ? parse_lever_csv(*in.bytes, f.path, read) : read_lever_csv(f.path, read);
  } catch (const InputError&) {
    in.error = std::current_exception();
    in.record.reset();
  }
  in.rocket_ref = rocket_arg;
  if (in.rocket_ref.empty() && in.bytes) {
    // A file that does not parse still names its rocket: its settings then match a rerun's.
    in.rocket_ref = in.record ? in.record->rocket_ref : peek_metadata(*in.bytes, "rocket");
    in.base = std::filesystem::path(f.path).parent_path();
  }
  return in;
}

const RocketCache::Entry& RocketCache::get(const std::string& rocket_arg, const std::string& record_ref,
                                           const std::string& csv_path) {
  // rocket_for_record resolves a CSV's relative `# rocket:` against the CSV's folder; a
  // --rocket or manifest rocket does not depend on the CSV.
  const std::string folder = rocket_arg.empty() ? std::filesystem::path(csv_path).parent_path().string() : "";
  const std::string key = rocket_arg + '\n' + record_ref + '\n' + folder;
  const std::lock_guard<std::mutex> lock(mutex_);
  auto& slot = entries_[key];
  if (slot) return *slot;
  slot = std::make_unique<Entry>();
  if (rocket_arg.empty() && record_ref.empty()) {
    slot->fingerprint = fnv1a64("rocket:none");
  }
  try {
    slot->rocket = rocket_for_record(rocket_arg, record_ref, csv_path, &slot->source);
    slot->fingerprint = rocket_fingerprint(slot->rocket);
  } catch (const InputError& e) {
    slot->error = std::current_exception();
    if (e.file() == csv_path) slot->csv_problem = e.problem();  // the same for every CSV of the key
    if (slot->fingerprint == 0) slot->fingerprint = fnv1a64("rocket:unresolved:" + key);
    return *slot;
  }
  try {
    slot->model = flight_model(slot->rocket, slot->source);
  } catch (const InputError&) {
    slot->model_error = std::current_exception();
  }
  return *slot;
}

std::uint64_t settings_hash(bool diagnose, const GoalRequest& goal, const std::string& rocket_arg,
                            const RocketCache::Entry& rocket) {
  std::uint64_t h = fnv1a64(kBatchSchema);
  h = fnv1a64(diagnose ? "|diagnose" : "|fit", h);
  // The goal decides a column of every row: a result decided against another goal is refitted.
  h = fnv1a64(fmt::format("|goal:{}|confidence:{}", goal.goal_mrad_s ? fmt::format("{}", *goal.goal_mrad_s) : "rocket",
                          goal.confidence),
              h);
  h = fnv1a64("|rocket:" + rocket_arg + "|", h);
  return fnv1a64(hash_string(rocket.fingerprint), h);
}

FlightOutcome process_flight(const BatchFlight& f, const LoadedFlight& in, const RocketCache::Entry& rocket,
                             std::uint64_t settings, bool diagnose, const GoalRequest& goal) {
  SummaryFields row;
  FlightError error;
  std::string report_text = "null";
  std::string label = f.flight;
  ojson diag(nullptr);
  try {
    if (in.error) std::rethrow_exception(in.error);
    if (!rocket.csv_problem.empty()) throw InputError(f.path, 0, 0, rocket.csv_problem);
    if (rocket.error) std::rethrow_exception(rocket.error);
    if (rocket.model_error) std::rethrow_exception(rocket.model_error);  // as fit_flight would throw it
    FlightOptions options;
    options.goal = goal;
    const Report report = fit_flight(*in.record, rocket.model, rocket.source, options);
    report_text = json_line(report);  // the bytes of to_json(report).dump(-1), tests/test_report.cpp
    add_report_fields(row, report);
    if (label.empty()) label = report.context.flight;
  } catch (...) {
    error = classify(f.path);
  }
  if (error.status == kExitOk && diagnose) {
    // A report is kept when the fit succeeded, even if the diagnosis then fails.
    try {
      diag = diagnose_json(f, *in.record, rocket.rocket, goal_spec(goal, rocket.rocket), row);
    } catch (const std::exception& e) {
      std::string what = e.what();
      std::replace(what.begin(), what.end(), '\n', ' ');
      error = {kExitFit, fmt::format("{}: diagnose failed: {}", f.path, what)};
      row.effects.reset();
    }
  }
  return finish(result_head(f, label, in, settings, error, row), report_text, diag, row);
}

FlightOutcome internal_error_outcome(const BatchFlight& f, const LoadedFlight& in, std::uint64_t settings,
                                     const std::string& what) {
  SummaryFields row;
  std::string line = what;
  std::replace(line.begin(), line.end(), '\n', ' ');
  const FlightError error{kExitInternal, fmt::format("{}: internal error: {}", f.path, line)};
  return finish(result_head(f, f.flight, in, settings, error, row), "null", ojson(nullptr), row);
}

}  // namespace lever::detail
