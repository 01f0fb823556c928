// One answer, many views: every shared quantity of a result (rate, sigma, total, goal decision,
// P(exceeds), the rate's interval, C, verdict, effects) is read back from each view as a user
// reads it (the table's text, the --json object, the HTML page's marked numbers, the batch
// summary row) and must agree with the others to the printed rounding. The comparator is shown
// to catch a view that is changed.
// GCC 12's <regex> warns -Wmaybe-uninitialized inside libstdc++ (the std::function of its NFA
// states, std_function.h) in the sanitizer build only: the library's false positive, not this
// file's. Off for this file, before the includes, since the warning is placed in std_function.h.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "lever/batch/summary.hpp"
#include "lever/estimation/detection.hpp"
#include "lever/estimation/discrepancy.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/diagnosis_report.hpp"
#include "lever/report/flight.hpp"
#include "lever/report/html.hpp"
#include "lever/report/report.hpp"
#include "lever/report/report_json.hpp"
#include "lever/sim/simulate.hpp"
#include "support/run_command.hpp"

#include "support/coverage_matrix.hpp"

using namespace lever;
using json = nlohmann::ordered_json;

namespace {

const std::string kShipped = std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv";

/// What one view says, as text at the digits it prints.
using View = std::map<std::string, std::string>;

/// The quantities two views share that print differently: a disagreement names the quantity.
std::vector<std::string> disagreements(const std::map<std::string, View>& views) {
  std::vector<std::string> out;
  std::map<std::string, std::pair<std::string, std::string>> first;  // quantity -> (view, value)
  for (const auto& [name, view] : views) {
    for (const auto& [q, v] : view) {
      auto it = first.find(q);
      if (it == first.end()) {
        first[q] = {name, v};
      } else if (it->second.second != v) {
        out.push_back(fmt::format("{}: {} says {}, {} says {}", q, it->second.first, it->second.second, name, v));
      }
    }
  }
  return out;
}

std::string fixed(double v, int decimals) { return fmt::format("{:.{}f}", v, decimals); }

std::string match(const std::string& text, const std::string& pattern, int group = 1) {
  std::smatch m;
  if (!std::regex_search(text, m, std::regex(pattern))) return "<missing>";
  return m[group].str();
}

/// The marked number under `key` of a page, shown text and exact value.
std::pair<std::string, double> marked(const std::string& page, const std::string& key) {
  std::smatch m;
  const std::string k = std::regex_replace(key, std::regex(R"re([.])re"), "\\.");
  if (!std::regex_search(page, m, std::regex("data-json=\"" + k + "\" data-value=\"([^\"]+)\">([^<]*)<")))
    return {"<missing>", NAN};
  return {m[2].str(), std::stod(m[1].str())};
}

// The decision as the table and the page word it, as the JSON names it.
std::string decision_of_word(const std::string& w) {
  return w == "EXCEEDS" ? "exceeds" : w == "meets" ? "meets" : w == "undecided" ? "undecided" : "<" + w + ">";
}

// --- the fit's views -------------------------------------------------------------------------

View fit_table_view(const std::string& t) {
  View v;
  v["rate"] = match(t, R"re(\|omega'\|  = +([0-9.]+) \+- +[0-9.]+ mrad/s)re");
  v["sigma"] = match(t, R"re(\|omega'\|  = +[0-9.]+ \+- +([0-9.]+) mrad/s)re");
  v["decision"] = decision_of_word(match(t, R"re(goal: (meets|EXCEEDS|undecided))re"));
  v["goal"] = match(t, R"re(the ([0-9.]+) mrad/s goal)re");
  v["p"] = match(t, R"re(P\(total > [0-9.]+ mrad/s\) = ([0-9.]+))re");
  v["interval"] = match(t, R"re(total ([0-9.]+ to [0-9.]+) mrad/s at)re");
  v["C"] = match(t, R"re(C = ([0-9.]+) \(momentum)re");
  return v;
}

View fit_json_view(const json& j) {
  const json& m = j["mallaunch"];
  View v;
  v["rate"] = fixed(m["rate_mrad_s"]["value"].get<double>(), 1);
  v["sigma"] = fixed(m["rate_mrad_s"]["sigma"].get<double>(), 1);
  v["decision"] = m["goal"]["decision"].get<std::string>();
  v["goal"] = fmt::format("{:g}", m["goal"]["mrad_s"].get<double>());
  v["p"] = fixed(m["goal"]["p_exceeds"].get<double>(), 3);
  v["interval"] = fixed(m["goal"]["total_rate_interval_mrad_s"][0].get<double>(), 2) + " to " +
                  fixed(m["goal"]["total_rate_interval_mrad_s"][1].get<double>(), 2);
  v["C"] = fixed(m["c_factor"].get<double>(), 5);
  return v;
}

// The marked numbers are checked against their exact value too: the shown text must be the
// exact value rounded.
View page_view(const std::string& page, const std::string& prefix, int rate_decimals, const std::string& rate_key) {
  View v;
  const auto shown = [&](const std::string& key, int decimals) {
    const auto [text, exact] = marked(page, prefix + key);
    if (text != "<missing>" && text != fixed(exact, decimals)) return "<shown " + text + " for " + fixed(exact, decimals) + ">";
    return text;
  };
  v["rate"] = shown(rate_key + ".value", rate_decimals);
  v["sigma"] = shown(rate_key + ".sigma", rate_decimals);
  v["p"] = shown("goal.p_exceeds", 3);
  v["interval"] = shown("goal.total_rate_interval_mrad_s.0", 2) + " to " + shown("goal.total_rate_interval_mrad_s.1", 2);
  v["goal"] = marked(page, prefix + "goal.mrad_s").first;
  v["decision"] = decision_of_word(match(page, R"re(<span class="(?:within|exceeds|undecided)">(meets|EXCEEDS|undecided)</span>)re"));
  return v;
}

View summary_view(const Report& r) {
  SummaryFields f;
  add_report_fields(f, r);
  View v;
  v["rate"] = fixed(*f.mallaunch_rate_mrad_s, 1);
  v["sigma"] = fixed(*f.mallaunch_rate_sigma_mrad_s, 1);
  v["decision"] = f.goal_decision;
  v["goal"] = fmt::format("{:g}", *f.goal_mrad_s);
  v["p"] = fixed(*f.p_exceeds, 3);
  return v;
}

std::map<std::string, View> fit_views(const Report& r) {
  std::map<std::string, View> views;
  views["table"] = fit_table_view(format_table(r));
  views["json"] = fit_json_view(json::parse(json_text(r)));
  views["html"] = page_view(fit_html(r), "mallaunch.", 1, "rate_mrad_s");
  views["summary"] = summary_view(r);
  return views;
}

// --- diagnose's views ------------------------------------------------------------------------

View diagnose_text_view(const std::string& t) {
  View v;
  v["total"] = match(t, R"re(total \|omega\| = ([0-9.]+) \+- [0-9.]+ mrad/s)re");
  v["sigma"] = match(t, R"re(total \|omega\| = [0-9.]+ \+- ([0-9.]+) mrad/s)re");
  v["decision"] = decision_of_word(match(t, R"re(goal: (meets|EXCEEDS|undecided))re"));
  v["p"] = match(t, R"re(P\(total > [0-9.]+ mrad/s\) = ([0-9.]+))re");
  v["interval"] = match(t, R"re(total ([0-9.]+ to [0-9.]+) mrad/s at)re");
  v["C"] = match(t, R"re(\(C = ([0-9.]+);)re");
  v["verdict"] = match(t, R"re(Verdict: (complete|explained|unexplained))re");
  // The effects the verdict names, as the JSON lists them ("none" when it names none).
  const std::string names = R"re(([a-z_]+(?: \+ [a-z_]+)*))re";
  if (v["verdict"] == "complete" || t.find("no catalog effect is significant") != std::string::npos) {
    v["effects"] = "none";
  } else {
    v["effects"] = match(t, v["verdict"] == "explained" ? "Verdict: explained by " + names : "Verdict: unexplained: named " + names);
  }
  return v;
}

View diagnose_json_view(const json& j) {
  const json& m = j["mallaunch"];
  View v;
  v["total"] = fixed(m["total_rate_mrad_s"]["value"].get<double>(), 2);
  v["sigma"] = fixed(m["total_rate_mrad_s"]["sigma"].get<double>(), 2);
  v["decision"] = m["goal"]["decision"].get<std::string>();
  v["p"] = fixed(m["goal"]["p_exceeds"].get<double>(), 3);
  v["interval"] = fixed(m["goal"]["total_rate_interval_mrad_s"][0].get<double>(), 2) + " to " +
                  fixed(m["goal"]["total_rate_interval_mrad_s"][1].get<double>(), 2);
  v["C"] = fixed(m["c_factor"].get<double>(), 5);
  v["verdict"] = j["verdict"].get<std::string>();
  std::string names;
  for (const auto& e : j["effects_found"]) names += (names.empty() ? "" : " + ") + e.get<std::string>();
  v["effects"] = names.empty() ? "none" : names;
  return v;
}

View diagnose_page_view(const std::string& page) {
  View v = page_view(page, "mallaunch.", 2, "total_rate_mrad_s");
  v["total"] = v["rate"];
  v.erase("rate");
  v.erase("goal");
  v["verdict"] = match(page, R"re(data-json="verdict" data-text="([a-z]+)")re");
  return v;
}

struct DiagnosedRecord {
  LeverRecord record;
  Rocket rocket;
};

std::map<std::string, View> diagnose_views(const DiagnosedRecord& in, const DiagnoseOptions& options) {
  const DiagnoseResult d = diagnose_flight(in.record, in.rocket, options);
  const std::vector<DetectionLimit> limits = detection_limits_after(in.rocket, d.samples_used, d, options);
  std::map<std::string, View> views;
  views["text"] = diagnose_text_view(format_diagnosis(d, "record", in.rocket.name, options.significance, limits));
  views["json"] = diagnose_json_view(diagnosis_json(d, "record", in.rocket.name, options.significance, limits));
  views["html"] = diagnose_page_view(diagnosis_html(d, in.rocket, select_samples(in.record), "record", options.significance, limits));
  // Effects: the JSON's list and the verdict sentence of the text name the same effects.
  return views;
}

void require_agreement(const std::map<std::string, View>& views) {
  for (const auto& [name, view] : views)
    for (const auto& [q, v] : view) {
      INFO(name << "." << q);
      CHECK(v.find("<") == std::string::npos);  // read, and shown as its exact value rounds
    }
  const std::vector<std::string> bad = disagreements(views);
  for (const std::string& b : bad) UNSCOPED_INFO(b);
  CHECK(bad.empty());
}

LeverRecord simulated(const std::string& rocket, double pitch_rate, double yaw_rate, std::uint64_t seed,
                      const HiddenEffects& hidden = {}) {
  SimRequest q;
  q.rocket = rocket_preset(rocket);
  q.rocket_ref = rocket;
  q.model = SimModel::kNonlinear;
  q.truth << 0.3e-3, -0.2e-3, pitch_rate * 1e-3, yaw_rate * 1e-3, 1.0e-3, 2.0e-3;
  q.dt_ms = 2.0;
  q.t_end_ms = 250.0;
  q.noise_mrad = 0.08;
  q.seed = seed;
  q.hidden = hidden;
  return simulate_flight(q);
}

}  // namespace

TEST_CASE("the comparator finds a view that prints another number", "[views]") {
  const Report r = fit_flight(read_lever_csv(kShipped), rocket_preset("gem8"), "gem8", FlightOptions{});
  std::map<std::string, View> views = fit_views(r);
  REQUIRE(disagreements(views).empty());
  // The table's probability changed by one in its last digit, and its decision word.
  std::string t = format_table(r);
  const std::string p = views["json"]["p"];
  const std::size_t at = t.find("= " + p + " (meets below");
  REQUIRE(at != std::string::npos);
  std::string altered = t;
  altered.replace(at + 2, p.size(), p == "1.000" ? "0.999" : "1.000");
  views["table"] = fit_table_view(altered);
  const std::vector<std::string> bad = disagreements(views);
  REQUIRE(bad.size() == 1);
  CHECK(bad[0].find("p: ") == 0);
  altered = t;
  altered.replace(altered.find("goal: EXCEEDS"), 13, "goal: meets  ");
  views["table"] = fit_table_view(altered);
  CHECK(disagreements(views).size() == 1);
  // A page whose shown text is not its exact value rounded.
  std::string page = fit_html(r);
  const auto [shown, exact] = marked(page, "mallaunch.rate_mrad_s.value");
  const std::size_t k = page.find("\">" + shown + "</span>");
  REQUIRE(k != std::string::npos);
  page.replace(k + 2, shown.size(), fixed(exact + 0.1, 1));
  views["table"] = fit_table_view(t);
  views["html"] = page_view(page, "mallaunch.", 1, "rate_mrad_s");
  CHECK(views["html"]["rate"].find("<shown") == 0);
}

TEST_CASE("the fit's table, JSON, page and summary row print one answer", "[views]") {
  const LeverRecord shipped = read_lever_csv(kShipped);
  for (const std::optional<double> goal : {std::optional<double>(), std::optional<double>(112.0), std::optional<double>(200.0)}) {
    FlightOptions o;
    o.goal.goal_mrad_s = goal;
    const Report r = fit_flight(shipped, rocket_preset("gem8"), "gem8", o);
    INFO("shipped GEM 8, goal " << (goal ? *goal : 10.0));
    require_agreement(fit_views(r));
  }
  // Simulated flights near the goal: each decision appears.
  std::map<std::string, int> seen;
  int seed = 1;
  for (const char* rocket : {"gem7", "gem8"}) {
    for (const double rate : {0.0, 20.0, 36.0, 60.0, 400.0}) {
      const Report r = fit_flight(simulated(rocket, rate, 0.4 * rate, static_cast<std::uint64_t>(seed++)),
                                  rocket_preset(rocket), rocket, FlightOptions{});
      INFO(rocket << " nose rate " << rate);
      const std::map<std::string, View> v = fit_views(r);
      require_agreement(v);
      ++seen[v.at("json").at("decision")];
    }
  }
  CHECK(seen["meets"] > 0);
  CHECK(seen["exceeds"] > 0);
}

TEST_CASE("diagnose's text, JSON and page print one answer", "[views]") {
  DiagnoseOptions options;
  std::vector<std::pair<std::string, DiagnosedRecord>> records;
  records.push_back({"shipped", {read_lever_csv(kShipped), rocket_preset("gem8")}});
  HiddenEffects launcher;
  launcher.launcher_rate_mrad_s = Eigen::Vector2d(6.0, -4.0);
  records.push_back({"launcher rate", {simulated("gem8", 30.0, 10.0, 7, launcher), rocket_preset("gem8")}});
  HiddenEffects bias;
  bias.sensor_bias_mrad = Eigen::Vector2d(0.5, -0.3);
  records.push_back({"sensor bias", {simulated("gem7", 200.0, -90.0, 8, bias), rocket_preset("gem7")}});
  HiddenEffects line;  // a look-alike pair: stiffness against the clock
  line.stiffness_factor = 1.05;
  records.push_back({"stiffness", {simulated("gem8", 300.0, 100.0, 9, line), rocket_preset("gem8")}});
  for (const auto& [name, rec] : records) {
    INFO(name);
    require_agreement(diagnose_views(rec, options));
  }
}

TEST_CASE("a batch's summary rows carry each flight's JSON goal, one bad file among 20", "[views][batch]") {
  namespace fs = std::filesystem;
  const fs::path dir = test::scratch_dir("views-batch");
  const fs::path archive = dir / "archive";
  fs::create_directories(archive);
  for (int i = 0; i < 19; ++i) {
    LeverRecord rec = simulated(i % 2 ? "gem7" : "gem8", 5.0 * i, 2.0 * i, static_cast<std::uint64_t>(100 + i));
    std::ofstream f(archive / fmt::format("f{:02d}.csv", i));
    f << "# rocket: " << (i % 2 ? "gem7" : "gem8") << "\n# t_eog_ms: 0\ntime_ms,pitch_mrad,yaw_mrad\n";
    for (std::size_t k = 0; k < rec.pitch.time_ms.size(); ++k)
      f << fmt::format("{},{},{}\n", rec.pitch.time_ms[k], rec.pitch.value_mrad[k], rec.yaw.value_mrad[k]);
  }
  std::ofstream(archive / "f19.csv") << "# rocket: gem8\n# t_eog_ms: 0\ntime_ms,pitch_mrad,yaw_mrad\n0,1,2\n5,abc,3\n";
  const test::CommandResult run =
      test::run_tool("lever-fit", fmt::format("batch {} -o {} --progress none --jobs 1", archive.string(), (dir / "out").string()));
  REQUIRE(run.exit_code == 5);
  std::ifstream rows(dir / "out" / "summary.csv");
  std::string header;
  std::getline(rows, header);
  std::vector<std::string> names;
  for (std::stringstream hs(header); std::getline(hs, names.emplace_back(), ',');) {}
  const auto col = [&](const std::string& n) { return static_cast<std::size_t>(std::find(names.begin(), names.end(), n) - names.begin()); };
  std::ifstream results(dir / "out" / "results.jsonl");
  int ok = 0, failed = 0;
  for (std::string line, row; std::getline(results, line) && std::getline(rows, row);) {
    const json l = json::parse(line);
    std::vector<std::string> cells;
    for (std::stringstream rs(row); std::getline(rs, cells.emplace_back(), ',');) {}
    if (l["status"] != "ok") {
      ++failed;
      CHECK(cells[col("goal_decision")].empty());
      continue;
    }
    ++ok;
    const json& g = l["report"]["mallaunch"]["goal"];
    CHECK(cells[col("goal_decision")] == g["decision"].get<std::string>());
    CHECK(std::stod(cells[col("p_exceeds")]) == g["p_exceeds"].get<double>());
    CHECK(std::stod(cells[col("mallaunch_rate_mrad_s")]) == l["report"]["mallaunch"]["rate_mrad_s"]["value"].get<double>());
    // And the same flight fitted alone prints that decision in its table.
    const test::CommandResult one = test::run_tool("lever-fit", l["path"].get<std::string>());
    REQUIRE(one.exit_code == 0);
    CHECK(fit_table_view(one.out)["decision"] == g["decision"].get<std::string>());
    CHECK(fit_table_view(one.out)["p"] == fixed(g["p_exceeds"].get<double>(), 3));
  }
  CHECK(ok == 19);
  CHECK(failed == 1);
}

TEST_CASE("diagnose's text, JSON and page print one answer on a record of every catalog effect, both rockets, "
          "and on an unexplained one", "[views][slow]") {
  DiagnoseOptions options;
  std::uint64_t seed = 31;
  std::map<std::string, int> verdicts;
  for (const std::string& kind : all_kinds()) {
    if (kind == kCleanKind || kind == kHighRateKind) continue;
    for (const char* rocket : {"gem7", "gem8"}) {
      const CoverageCase c = make_coverage_case(kind, rocket, seed++);
      INFO(kind << " on " << rocket);
      const std::map<std::string, View> v = diagnose_views({coverage_record(c), c.request.rocket}, options);
      require_agreement(v);
      ++verdicts[v.at("json").at("verdict")];
    }
  }
  // A 17 Hz line of 0.3 mrad in both channels: no catalog effect makes it.
  LeverRecord line = simulated("gem8", 100.0, 40.0, 77);
  for (Channel* ch : {&line.pitch, &line.yaw})
    for (std::size_t i = 0; i < ch->time_ms.size(); ++i)
      ch->value_mrad[i] += 0.3 * std::sin(2.0 * std::numbers::pi * 17.0 * (ch->time_ms[i] - line.t_eog_ms) * 1e-3);
  const std::map<std::string, View> v = diagnose_views({line, rocket_preset("gem8")}, options);
  INFO("a 17 Hz line");
  CHECK(v.at("json").at("verdict") == "unexplained");
  require_agreement(v);
  CHECK(verdicts["explained"] > 0);
}

