// Tests of `lever-fit batch` and `lever-fit merge` (batch.hpp, docs/batch.md): an archive of
// 500 simulated GEM 8 flights, a few deliberately broken, fitted in-process and by the real
// executable; single-flight equality, error records, determinism across --jobs, --resume,
// SIGTERM and SIGKILL midway, shards merged.
#include <catch2/catch.hpp>

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "lever/batch/batch.hpp"
#include "lever/batch/files.hpp"
#include "lever/batch/summary.hpp"
#include "lever/error_status.hpp"
#include "lever/app/cli_fit.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/batch/progress.hpp"
#include "lever/model/rocket.hpp"
#include "lever/sim/simulate.hpp"
#include "support/run_command.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using lever::test::run_tool;
using lever::test::scratch_dir;
using lever::test::slurp;

namespace {

std::string flight_csv(int i, bool with_rocket = true) {
  lever::SimRequest req;
  req.rocket = lever::rocket_preset("gem8");
  req.rocket_ref = with_rocket ? "gem8" : "";
  req.flight = fmt::format("sim-{:04}", i);
  std::mt19937_64 rng(static_cast<std::uint64_t>(i) + 12345u);
  std::normal_distribution<double> angle(0.0, 1e-3), rate(0.0, 0.25);
  req.truth << angle(rng), angle(rng), rate(rng), rate(rng), angle(rng), angle(rng);
  req.t_end_ms = 200.0;
  req.dt_ms = 8.0;  // 26 instants, both channels: GEM 8 size (47 samples)
  req.noise_mrad = 0.05;
  req.seed = static_cast<std::uint64_t>(i) + 1u;
  std::ostringstream out;
  lever::write_lever_csv(out, lever::simulate_flight(req));
  std::string text = out.str();
  if (!with_rocket) {
    // No `# rocket:` line at all.
    std::string kept;
    std::istringstream in(text);
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("# rocket:", 0) != 0) kept += line + "\n";
    }
    text = kept;
  }
  return text;
}

/// A GEM 8-size flight named to come first in path order.
std::string first_flight_csv() {
  lever::SimRequest req;
  req.rocket = lever::rocket_preset("gem8");
  req.rocket_ref = "gem8";
  req.flight = "first";
  req.truth << 1e-3, -1e-3, 0.2, -0.1, 1e-3, 0.0;
  req.t_end_ms = 250.0;
  req.dt_ms = 2.5;
  req.noise_mrad = 0.1;
  req.seed = 7;
  std::ostringstream out;
  lever::write_lever_csv(out, lever::simulate_flight(req));
  return out.str();
}

/// True once FILE holds a complete line (absent or empty: false).
bool journal_has_a_line(const fs::path& file) {
  std::ifstream in(file);
  std::string line;
  return std::getline(in, line) && !in.eof();
}

void write_text(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}

std::string replace_first(std::string s, const std::string& from, const std::string& to) {
  const auto k = s.find(from);
  REQUIRE(k != std::string::npos);
  return s.replace(k, from.size(), to);
}

struct Archive {
  fs::path dir;
  std::vector<std::string> good;                 ///< paths as the batch names them
  std::map<std::string, std::string> broken;     ///< path -> part of the expected error
};

/// `count` flights under dir/<year>/flight-NNNN.csv; with `broken`, six of them spoiled.
Archive make_archive(const std::string& name, std::size_t count, bool broken) {
  Archive a;
  a.dir = scratch_dir(name);
  const std::map<int, std::pair<std::string, std::string>> spoil = {
      {17, {"header", "yaw_furlong"}}, {111, {"header", "yaw_furlong"}}, {42, {"nan", "nan"}},
      {333, {"nan", "nan"}},           {250, {"rocket", "no rocket"}},  {499, {"rocket", "no rocket"}}};
  for (int i = 0; i < static_cast<int>(count); ++i) {
    const fs::path p = a.dir / fmt::format("{}", 2015 + i % 5) / fmt::format("flight-{:04}.csv", i);
    const auto s = broken ? spoil.find(i) : spoil.end();
    if (s == spoil.end()) {
      write_text(p, flight_csv(i));
      a.good.push_back(p.lexically_normal().generic_string());
      continue;
    }
    std::string text = flight_csv(i, s->second.first != "rocket");
    if (s->second.first == "header") text = replace_first(text, "yaw_mrad", "yaw_furlong");
    if (s->second.first == "nan") {
      // The third data row's pitch value.
      std::size_t pos = text.find("time_ms");
      for (int k = 0; k < 3; ++k) pos = text.find('\n', pos) + 1;
      const std::size_t comma = text.find(',', pos);
      const std::size_t comma2 = text.find(',', comma + 1);
      text.replace(comma + 1, comma2 - comma - 1, "nan");
    }
    write_text(p, text);
    a.broken[p.lexically_normal().generic_string()] = s->second.second;
  }
  std::sort(a.good.begin(), a.good.end());
  return a;
}

const Archive& archive500() {
  static const Archive a = make_archive("batch-archive-500", 500, true);
  return a;
}

lever::BatchOptions options(const fs::path& input, const fs::path& out, int jobs) {
  lever::BatchOptions o;
  o.inputs = {input.string()};
  o.outdir = out;
  o.jobs = jobs;
  o.progress = lever::ProgressMode::kNone;
  o.handle_signals = false;
  return o;
}

lever::BatchStats run_in_process(const lever::BatchOptions& o, std::string* log = nullptr) {
  std::ostringstream err;
  const lever::BatchStats s = lever::run_batch(o, err);
  if (log) *log = err.str();
  return s;
}

std::vector<json> read_jsonl(const fs::path& p) {
  std::vector<json> out;
  std::ifstream in(p, std::ios::binary);
  for (std::string line; std::getline(in, line);) out.push_back(json::parse(line));  // throws if torn
  return out;
}

std::string last_line(const std::string& s) {
  std::string t = s;
  while (!t.empty() && t.back() == '\n') t.pop_back();
  const auto nl = t.rfind('\n');
  return nl == std::string::npos ? t : t.substr(nl + 1);
}

/// The single-flight `--json` result in-process (run_fit), or its error line.
struct Single {
  int status;
  json report;
  std::string error;
};
Single single(const std::string& path) {
  lever::FitCommand cmd;
  cmd.data_path = path;
  cmd.json = true;
  std::ostringstream out, err;
  Single s;
  s.status = lever::run_fit(cmd, out, err);
  if (s.status == 0) s.report = json::parse(out.str());
  std::string e = err.str();
  if (e.rfind("lever-fit: ", 0) == 0) e = e.substr(11);
  while (!e.empty() && e.back() == '\n') e.pop_back();
  s.error = e;
  return s;
}

/// The reference unsharded run of the 500 archive (jobs 1), made once.
const fs::path& reference500() {
  static const fs::path out = [] {
    const fs::path o = scratch_dir("batch-out-ref500");
    const lever::BatchStats s = run_in_process(options(archive500().dir, o, 1));
    REQUIRE(s.total == 500);
    REQUIRE(s.in_place);  // one worker: every line reaches the journal in path order
    return o;
  }();
  return out;
}

bool same_files(const fs::path& a, const fs::path& b) {
  return slurp(a / "results.jsonl") == slurp(b / "results.jsonl") && slurp(a / "summary.csv") == slurp(b / "summary.csv");
}

std::vector<std::string> leftovers(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (n != "results.jsonl" && n != "summary.csv" && n != ".lever-batch.lock" && n != "shard.json" && n != "done.json") {
      names.push_back(n);
    }
  }
  return names;
}

/// Start `lever-fit args...` in the background (stdout and stderr to files in `dir`), with
/// `env` ("NAME=value") added to this process's environment.
pid_t spawn_lever_fit(const std::vector<std::string>& args, const fs::path& dir,
                      const std::vector<std::string>& env = {}) {
  const std::string exe = std::string(LEVER_BINARY_DIR) + "/lever-fit";
  std::vector<std::string> all = {exe};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<std::string> vars = env;
  for (char** e = environ; *e != nullptr; ++e) vars.emplace_back(*e);  // the first of a name wins
  const std::string out = (dir / "spawn.out").string(), err = (dir / "spawn.err").string();
  std::vector<char*> argv, envp;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  for (auto& v : vars) envp.push_back(v.data());
  envp.push_back(nullptr);
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    const int o = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int e = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(o, 1);
    ::dup2(e, 2);
    ::execve(exe.c_str(), argv.data(), envp.data());
    ::_exit(127);
  }
  return pid;
}

/// Complete result lines of a journal (each is followed by a '#' line with its summary row).
std::size_t journal_results(const std::string& text) {
  std::size_t n = 0, pos = 0;
  while (pos < text.size()) {
    const auto nl = text.find('\n', pos);
    if (nl == std::string::npos) break;
    if (text[pos] == '{') ++n;
    pos = nl + 1;
  }
  return n;
}

/// The run killed midway holds (LEVER_TEST_HOLD, docs/batch.md "Test hook") after this many
/// flights of archive500: the test waits for that event, not for a guessed time.
constexpr std::size_t kHoldAfter = 100;

std::string hold_variable(const fs::path& release) {
  return fmt::format("LEVER_TEST_HOLD={}:{}", kHoldAfter, release.string());
}

/// Wait until the run `pid` holds: `release`.held exists. Fails if the process ends first; the
/// bound is only there so that a broken hook fails the test instead of hanging it.
void wait_until_held(pid_t pid, const fs::path& release) {
  const fs::path marker = release.string() + ".held";
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(5);
  std::error_code ec;
  while (!fs::exists(marker, ec)) {
    int status = 0;
    REQUIRE(::waitpid(pid, &status, WNOHANG) == 0);  // still running
    REQUIRE(std::chrono::steady_clock::now() < deadline);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

}  // namespace

TEST_CASE("batch: hashes, shards, manifest cells, progress text", "[batch]") {
  CHECK(lever::fnv1a64("") == 0xcbf29ce484222325ull);
  CHECK(lever::fnv1a64("a") == 0xaf63dc4c8601ec8cull);
  CHECK(lever::fnv1a64("foobar") == 0x85944171f73967e8ull);
  CHECK(lever::hash_string(0xaf63dc4c8601ec8cull) == "fnv1a64:af63dc4c8601ec8c");
  // done.json's word-wise FNV-1a (values from an independent Python implementation), the same
  // value however the bytes are cut into pieces.
  auto word_hash = [](std::initializer_list<std::string_view> pieces) {
    lever::WordHash h;
    for (const std::string_view p : pieces) h.update(p);
    return h.value();
  };
  CHECK(word_hash({}) == 0xaf63bd4c8601b7dfull);
  CHECK(word_hash({"a"}) == 0x089be307b544f397ull);
  CHECK(word_hash({"foobar"}) == 0xa1a073430586a9edull);
  CHECK(word_hash({"0123456789abcdef"}) == 0x807d051569cf61ffull);
  const std::string line = "{\"schema\":\"lever-fit-batch/1\"}\n";
  CHECK(word_hash({line}) == 0x97b9c4242a8c3c11ull);
  for (std::size_t a = 0; a <= line.size(); ++a) {
    for (std::size_t b = a; b <= line.size(); b += 3) {
      const std::string_view v(line);
      CHECK(word_hash({v.substr(0, a), v.substr(a, b - a), v.substr(b)}) == 0x97b9c4242a8c3c11ull);
    }
  }
  CHECK(lever::word_hash_string(0x089be307b544f397ull) == "fnv1a64w:089be307b544f397");

  CHECK(lever::parse_shard("3/8").index == 3);
  CHECK(lever::parse_shard("3/8").count == 8);
  for (const char* bad : {"0/3", "4/3", "1", "a/b", "1/0", "-1/2", "1/2x", "/2"}) {
    INFO(bad);
    CHECK_THROWS_AS(lever::parse_shard(bad), lever::UsageError);
  }
  // Stable (depends on the path only) and roughly even.
  std::vector<int> counts(4, 0);
  for (int i = 0; i < 4000; ++i) {
    const std::string rel = fmt::format("{}/flight-{:04}.csv", 2015 + i % 5, i);
    const int s = lever::shard_of(rel, 4);
    REQUIRE(s >= 1);
    REQUIRE(s <= 4);
    CHECK(s == lever::shard_of(rel, 4));
    ++counts[static_cast<std::size_t>(s - 1)];
  }
  for (int c : counts) CHECK(std::abs(c - 1000) < 120);

  // Summary rows quote what needs quoting and leave absent numbers empty.
  const nlohmann::ordered_json r = {{"path", "a,b.csv"}, {"flight", "x\"y"}, {"status", "error"},
                                    {"hash", nullptr},   {"rocket", "gem8"},  {"error", "a.csv:3:1: bad \"cell\""}};
  const std::string row = lever::summary_row(lever::summary_fields(r));
  CHECK(row.rfind("\"a,b.csv\",\"x\"\"y\",error,,gem8,", 0) == 0);
  CHECK(row.find("\"a.csv:3:1: bad \"\"cell\"\"\"") != std::string::npos);
  const auto cells = [](const std::string& s) {
    std::size_t n = 1;
    bool q = false;
    for (char c : s) {
      if (c == '"') q = !q;
      if (c == ',' && !q) ++n;
    }
    return n;
  };
  CHECK(cells(row) == cells(lever::summary_header()));

  CHECK(lever::Progress::format_duration(4.2) == "5 s");
  CHECK(lever::Progress::format_duration(125) == "2:05");
  CHECK(lever::Progress::format_duration(3725) == "1:02:05");
  std::ostringstream sink;
  const lever::Progress bar(sink, lever::Progress::Style::kBar, 200, "lever-fit batch", 10.0);
  const std::string b = bar.render(50, 2, 100.0, 1.0);
  CHECK(b.find(" 25% [#######.....................] 50/200 flights, 100/s, 2 s left, 2 failed") == 0);
  const lever::Progress lines(sink, lever::Progress::Style::kLines, 200, "lever-fit batch", 10.0);
  CHECK(lines.render(50, 0, 100.0, 1.0) == "lever-fit batch: 50/200 flights (25%), 100/s, 1 s elapsed, about 2 s left");
}

TEST_CASE("batch: 500 flights equal their single-flight --json results, broken ones carry their errors", "[batch]") {
  const Archive& a = archive500();
  const fs::path& out = reference500();
  const std::vector<json> lines = read_jsonl(out / "results.jsonl");
  REQUIRE(lines.size() == 500);
  std::vector<std::string> paths;
  for (const json& l : lines) paths.push_back(l["path"]);
  CHECK(std::is_sorted(paths.begin(), paths.end()));

  std::size_t good = 0, bad = 0;
  for (const json& l : lines) {
    const std::string path = l["path"];
    INFO(path);
    CHECK(l["schema"] == "lever-fit-batch/2");
    CHECK(l["hash"] == lever::hash_string(lever::fnv1a64(slurp(path))));
    const Single s = single(path);  // in-process: the code path of `lever-fit PATH --json`
    if (a.broken.count(path) > 0) {
      ++bad;
      CHECK(l["status"] == "error");
      CHECK(l["report"].is_null());
      CHECK(l["exit_status"] == s.status);
      CHECK(s.status == 3);
      CHECK(l["error"] == s.error);
      const std::string e = l["error"];
      CHECK(e.find(path) != std::string::npos);
      CHECK(e.find('\n') == std::string::npos);
      CHECK(e.find(a.broken.at(path)) != std::string::npos);
    } else {
      ++good;
      CHECK(l["status"] == "ok");
      CHECK(l["error"].is_null());
      REQUIRE(s.status == 0);
      CHECK(l["report"] == s.report);
      CHECK(l["flight"] == s.report["input"]["flight"]);
    }
  }
  CHECK(good == 494);
  CHECK(bad == 6);

  // The real executable, for a sample of ten good flights.
  for (std::size_t k = 0; k < 10; ++k) {
    const std::string& path = a.good[k * 47];
    const auto it = std::find_if(lines.begin(), lines.end(), [&](const json& l) { return l["path"] == path; });
    REQUIRE(it != lines.end());
    const lever::test::CommandResult r = run_tool("lever-fit", "'" + path + "' --json");
    INFO(path << "\n" << r.err);
    REQUIRE(r.exit_code == 0);
    CHECK((*it)["report"] == json::parse(r.out));
  }

  // summary.csv: header plus one row per flight, in the same order.
  std::ifstream csv(out / "summary.csv");
  std::string header;
  std::getline(csv, header);
  CHECK(header == lever::summary_header());
  std::vector<std::string> names;
  {
    std::stringstream hs(header);
    for (std::string c; std::getline(hs, c, ',');) names.push_back(c);
  }
  const auto column = [&](const std::string& name) {
    const auto it = std::find(names.begin(), names.end(), name);
    REQUIRE(it != names.end());
    return static_cast<std::size_t>(it - names.begin());
  };
  const auto fmt_num = [](const json& v) { return v.is_number_float() ? fmt::format("{}", v.get<double>()) : v.dump(); };
  std::size_t rows = 0;
  for (std::string row; std::getline(csv, row); ++rows) {
    REQUIRE(rows < paths.size());
    CHECK(row.rfind(paths[rows] + ",", 0) == 0);
    const json& l = lines[rows];
    if (l["status"] != "ok") {
      CHECK(row.find(",error,") != std::string::npos);
      continue;
    }
    std::vector<std::string> cells;
    std::stringstream rs(row);
    for (std::string c; std::getline(rs, c, ',');) cells.push_back(c);
    if (!row.empty() && row.back() == ',') cells.emplace_back();
    REQUIRE(cells.size() == names.size());
    const json& rep = l["report"];
    CHECK(cells[column("status")] == "ok");
    CHECK(cells[column("pitch_samples")] == fmt_num(rep["input"]["pitch_samples"]));
    CHECK(cells[column("theta_n0_mrad")] == fmt_num(rep["estimates"]["theta_n0_mrad"]["value"]));
    CHECK(cells[column("psi_rate_n0_sigma_mrad_s")] == fmt_num(rep["estimates"]["psi_rate_n0_mrad_s"]["sigma"]));
    CHECK(cells[column("mallaunch_rate_mrad_s")] == fmt_num(rep["mallaunch"]["rate_mrad_s"]["value"]));
    CHECK(cells[column("exceeds_goal")] == rep["mallaunch"]["exceeds_goal"].dump());
    CHECK(cells[column("whiteness_p")] == fmt_num(rep["residuals"]["ljung_box"]["p_value"]));
    CHECK(cells[column("sigma_basis")] == rep["sigma_basis"].get<std::string>());
    CHECK(cells[column("warnings")] == std::to_string(rep["warnings"].size()));
    CHECK(cells[column("effects_found")].empty());
    CHECK(cells[column("error")].empty());
  }
  CHECK(rows == 500);
}

TEST_CASE("batch: each summary row, made from the typed report, equals the row made from its stored JSON line", "[batch]") {
  const fs::path& out = reference500();
  std::ifstream results(out / "results.jsonl", std::ios::binary), summary(out / "summary.csv", std::ios::binary);
  std::string line, row;
  REQUIRE(std::getline(summary, row));  // the header
  std::size_t n = 0, ok = 0;
  while (std::getline(results, line)) {
    REQUIRE(std::getline(summary, row));
    const nlohmann::ordered_json j = nlohmann::ordered_json::parse(line);
    INFO(j["path"]);
    CHECK(lever::summary_row(lever::summary_fields(j)) == row);
    ok += j["status"] == "ok" ? 1 : 0;
    ++n;
  }
  CHECK(n == 500);
  CHECK(ok == 494);
  CHECK_FALSE(std::getline(summary, row));
}

TEST_CASE("batch: --jobs 1 and --jobs 2 (the executable) give byte-identical outputs, exit status 5", "[batch]") {
  const Archive& a = archive500();
  const fs::path out2 = scratch_dir("batch-out-jobs2");
  const fs::path plot = out2.parent_path() / "batch-mallaunch.png";
  const lever::test::CommandResult r = run_tool(
      "lever-fit", "batch '" + a.dir.string() + "' -o '" + out2.string() + "' --jobs 2 --summary-plot '" + plot.string() + "'");
  INFO(r.err);
  CHECK(r.exit_code == lever::kExitSomeFailed);
  CHECK(r.out.empty());
  const std::string summary = last_line(r.err);
  CHECK(summary.find("500 flights: 494 ok, 6 failed") != std::string::npos);
  CHECK(same_files(reference500(), out2));
  CHECK(leftovers(out2).empty());
  // The histogram is a PNG.
  const std::string png = slurp(plot);
  REQUIRE(png.size() > 1000);
  CHECK(png.substr(1, 3) == "PNG");
}

TEST_CASE("batch: --resume after a complete run does no work and changes nothing", "[batch]") {
  const Archive& a = archive500();
  const fs::path out = scratch_dir("batch-out-resume");
  fs::copy(reference500(), out, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
  lever::BatchOptions o = options(a.dir, out, 2);
  o.resume = true;
  const lever::BatchStats s = run_in_process(o);
  CHECK(s.fitted == 0);
  CHECK(s.reused == 500);
  CHECK(s.ok == 494);
  CHECK(s.failed == 6);
  CHECK(s.exit_status() == lever::kExitSomeFailed);
  CHECK_FALSE(s.in_place);  // the reused lines are in results.jsonl, not the journal: rebuilt
  CHECK(same_files(reference500(), out));

  SECTION("--retry-failed fits the failed ones again, and only them") {
    o.retry_failed = true;
    const lever::BatchStats t = run_in_process(o);
    CHECK(t.fitted == 6);
    CHECK(t.reused == 494);
    CHECK(same_files(reference500(), out));
  }
  SECTION("a changed file is fitted again") {
    const std::string path = a.good[3];
    const std::string original = slurp(path);
    write_text(path, replace_first(original, "# flight: ", "# flight: changed-"));
    const lever::BatchStats t = run_in_process(o);
    write_text(path, original);
    CHECK(t.fitted == 1);
    const std::vector<json> lines = read_jsonl(out / "results.jsonl");
    const auto it = std::find_if(lines.begin(), lines.end(), [&](const json& l) { return l["path"] == path; });
    REQUIRE(it != lines.end());
    CHECK((*it)["flight"].get<std::string>().rfind("changed-", 0) == 0);
  }
  SECTION("another rocket is another setting") {
    o.rocket = "gem7";
    const lever::BatchStats t = run_in_process(o);
    CHECK(t.reused == 0);
    CHECK(t.fitted == 500);
  }
}

TEST_CASE("batch: lines held back behind a slow flight go out of order past the limit, rebuilt files equal renamed ones",
          "[batch]") {
  const Archive a = make_archive("batch-archive-held", 300, false);
  write_text(a.dir / "0000-first.csv", first_flight_csv());  // first in path order
  const fs::path in_order = scratch_dir("batch-out-held-jobs1"), held = scratch_dir("batch-out-held-jobs2");
  const lever::BatchStats s1 = run_in_process(options(a.dir, in_order, 1));
  CHECK(s1.ok == 301);
  CHECK(s1.in_place);
  lever::BatchOptions o = options(a.dir, held, 2);
  o.max_held_lines = 8;
  // Flight 0 is slow by decree, not by size: it starts only once the journal holds a line,
  // which (flight 0 being the first in path order) can only be one written out of order.
  o.before_flight = [&held](std::size_t i) {
    while (i == 0 && !journal_has_a_line(held / lever::kJournalName)) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));  // the poll of an event
    }
  };
  const lever::BatchStats s2 = run_in_process(o);
  CHECK(s2.ok == 301);
  CHECK_FALSE(s2.in_place);
  CHECK(same_files(in_order, held));
  CHECK(leftovers(held).empty());
}

TEST_CASE("batch: SIGTERM midway leaves parseable outputs, --resume completes them", "[batch]") {
  const Archive& a = archive500();
  const fs::path& ref = reference500();
  const fs::path out = scratch_dir("batch-out-sigterm");
  const fs::path release = out.parent_path() / "sigterm-release";  // never created: held until stopped
  const pid_t pid = spawn_lever_fit({"batch", a.dir.string(), "-o", out.string(), "--jobs", "2"}, out.parent_path(),
                                    {hold_variable(release)});
  wait_until_held(pid, release);
  // Held: the first kHoldAfter flights are in the journal, on disk; none is running.
  CHECK(journal_results(slurp(out / "journal.jsonl")) == kHoldAfter);
  REQUIRE(::kill(pid, SIGTERM) == 0);
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  const std::string err = slurp(out.parent_path() / "spawn.err");
  INFO(err);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 128 + SIGTERM);
  CHECK(last_line(err).find("stopped by SIGTERM") != std::string::npos);
  CHECK(last_line(err).find(fmt::format("{} of 500 flights done", kHoldAfter)) != std::string::npos);

  const std::vector<json> partial = read_jsonl(out / "results.jsonl");  // every line parses
  CHECK(partial.size() == kHoldAfter);
  CHECK(leftovers(out).empty());  // no journal, no temporary file
  std::ifstream csv(out / "summary.csv");
  std::size_t rows = 0;
  for (std::string row; std::getline(csv, row);) ++rows;
  CHECK(rows == partial.size() + 1);

  // A clean stop leaves no journal, yet the folder says it is unfinished: merge refuses it.
  CHECK(fs::exists(out / "shard.json"));
  CHECK_FALSE(fs::exists(out / "done.json"));
  const fs::path merged = scratch_dir("batch-out-sigterm-merged");
  lever::test::CommandResult m = run_tool("lever-fit", "merge '" + out.string() + "' -o '" + merged.string() + "'");
  CHECK(m.exit_code == lever::kExitInput);
  CHECK(m.err == "lever-fit: " + out.string() +
                     ": shard 1/1 did not finish (no done.json: stopped, killed or still running); finish it with "
                     "`lever-fit batch ... --shard 1/1 --resume`, or merge with --allow-partial\n");

  lever::BatchOptions o = options(a.dir, out, 2);
  o.resume = true;
  const lever::BatchStats s = run_in_process(o);
  CHECK(s.reused == partial.size());
  CHECK(s.fitted == 500 - partial.size());
  CHECK(same_files(ref, out));
  // --resume finished it.
  CHECK(fs::exists(out / "done.json"));
  m = run_tool("lever-fit", "merge '" + out.string() + "' -o '" + merged.string() + "'");
  CHECK(m.exit_code == lever::kExitSomeFailed);  // archive500's broken flights
  CHECK(same_files(ref, merged));
}

TEST_CASE("batch: SIGKILL midway never leaves a half file, --resume uses the journal", "[batch]") {
  const Archive& a = archive500();
  const fs::path& ref = reference500();
  const fs::path out = scratch_dir("batch-out-sigkill");
  const fs::path release = out.parent_path() / "sigkill-release";
  const pid_t pid = spawn_lever_fit({"batch", a.dir.string(), "-o", out.string(), "--jobs", "2"}, out.parent_path(),
                                    {hold_variable(release)});
  wait_until_held(pid, release);
  REQUIRE(::kill(pid, SIGKILL) == 0);
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  CHECK(WIFSIGNALED(status));
  // No final file was started: they only ever appear whole, by rename.
  CHECK_FALSE(fs::exists(out / "results.jsonl"));
  CHECK_FALSE(fs::exists(out / "summary.csv"));
  const std::string journal = slurp(out / "journal.jsonl");
  const std::size_t complete = journal_results(journal);
  CHECK(complete == kHoldAfter);  // what the hold had made durable, nothing torn after it
  CHECK((!journal.empty() && journal.back() == '\n'));

  lever::BatchOptions o = options(a.dir, out, 2);
  o.resume = true;
  const lever::BatchStats s = run_in_process(o);
  CHECK(s.reused == complete);
  CHECK(s.fitted == 500 - complete);
  CHECK(same_files(ref, out));
  CHECK(leftovers(out).empty());
}

TEST_CASE("batch: the test hook holds a run after N flights until released, and a relative path is in OUTDIR",
          "[batch]") {
  const Archive& a = archive500();
  const fs::path out = scratch_dir("batch-out-hold");
  const pid_t pid = spawn_lever_fit({"batch", a.dir.string(), "-o", out.string(), "--jobs", "2"}, out.parent_path(),
                                    {fmt::format("LEVER_TEST_HOLD={}:release", kHoldAfter)});
  wait_until_held(pid, out / "release");
  CHECK(journal_results(slurp(out / "journal.jsonl")) == kHoldAfter);
  std::ofstream(out / "release").close();
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  INFO(slurp(out.parent_path() / "spawn.err"));
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == lever::kExitSomeFailed);  // finished: archive500's broken flights
  CHECK(same_files(reference500(), out));  // held or not, the same bytes (and renamed in place)
  CHECK(fs::exists(out / "done.json"));
  CHECK(leftovers(out) == std::vector<std::string>{"release", "release.held"});

  // A malformed value is a bad invocation, before anything is written.
  const fs::path bad = scratch_dir("batch-out-hold-bad");
  const pid_t p2 = spawn_lever_fit({"batch", a.dir.string(), "-o", bad.string()}, bad.parent_path(),
                                   {"LEVER_TEST_HOLD=many:release"});
  REQUIRE(::waitpid(p2, &status, 0) == p2);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == lever::kExitUsage);
  CHECK(slurp(bad.parent_path() / "spawn.err") ==
        "lever-fit: LEVER_TEST_HOLD: 'many:release' is not N:PATH (a test hook)\n");
  CHECK(fs::is_empty(bad));
}

TEST_CASE("batch: two shards merged equal the unsharded run", "[batch]") {
  const Archive& a = archive500();
  const fs::path s1 = scratch_dir("batch-out-shard1"), s2 = scratch_dir("batch-out-shard2");
  const fs::path merged = scratch_dir("batch-out-merged");
  lever::BatchOptions o = options(a.dir, s1, 2);
  o.shard = lever::parse_shard("1/2");
  const lever::BatchStats r1 = run_in_process(o);
  o.outdir = s2;
  o.shard = lever::parse_shard("2/2");
  const lever::BatchStats r2 = run_in_process(o);
  CHECK(r1.total + r2.total == 500);
  CHECK(r1.total > 200);
  CHECK(r2.total > 200);
  // Disjoint shares, by the relative path.
  std::set<std::string> first;
  for (const json& l : read_jsonl(s1 / "results.jsonl")) {
    first.insert(l["path"]);
    CHECK(lever::shard_of(l["rel"].get<std::string>(), 2) == 1);
  }
  for (const json& l : read_jsonl(s2 / "results.jsonl")) CHECK(first.count(l["path"]) == 0);

  const lever::test::CommandResult r =
      run_tool("lever-fit", "merge '" + s2.string() + "' '" + s1.string() + "' -o '" + merged.string() + "'");
  INFO(r.err);
  CHECK(r.exit_code == lever::kExitSomeFailed);
  CHECK(last_line(r.err).find("500 flights from 2 folders: 494 ok, 6 failed") != std::string::npos);
  CHECK(same_files(reference500(), merged));

  CHECK(fs::exists(merged / "done.json"));  // the merged folder is a finished 1/1 shard itself
  lever::WordHash results_hash;
  results_hash.update(slurp(s1 / "results.jsonl"));
  CHECK(json::parse(slurp(s1 / "done.json"))["results"] == lever::word_hash_string(results_hash.value()));

  // A shard folder finished by an older lever-fit: its done.json has the byte-wise
  // "fnv1a64:" hash of results.jsonl, which merge still checks.
  json old_done = json::parse(slurp(s1 / "done.json"));
  old_done["results"] = lever::hash_string(lever::fnv1a64(slurp(s1 / "results.jsonl")));
  std::ofstream(s1 / "done.json", std::ios::trunc) << old_done.dump() << '\n';
  const fs::path merged_old = scratch_dir("batch-out-merged-old");
  const lever::test::CommandResult r_old =
      run_tool("lever-fit", "merge '" + s2.string() + "' '" + s1.string() + "' -o '" + merged_old.string() + "'");
  INFO(r_old.err);
  CHECK(r_old.exit_code == lever::kExitSomeFailed);
  CHECK(same_files(reference500(), merged_old));
  old_done["results"] = lever::hash_string(lever::fnv1a64(slurp(s1 / "results.jsonl") + " "));
  std::ofstream(s1 / "done.json", std::ios::trunc) << old_done.dump() << '\n';
  const lever::test::CommandResult r_bad =
      run_tool("lever-fit", "merge '" + s2.string() + "' '" + s1.string() + "' -o '" + merged_old.string() + "'");
  CHECK(r_bad.exit_code == lever::kExitInput);
  CHECK(r_bad.err.find("does not match") != std::string::npos);
}

namespace {

/// `lever-fit merge ARGS -o OUT` must refuse with exactly one line naming `who` and saying `what`.
void check_refused(const std::string& args, const std::string& who, const std::string& what) {
  const fs::path out = scratch_dir("batch-out-refused");
  const lever::test::CommandResult r = run_tool("lever-fit", "merge " + args + " -o '" + out.string() + "'");
  INFO(r.err);
  CHECK(r.exit_code == lever::kExitInput);
  CHECK(r.err.rfind("lever-fit: " + who, 0) == 0);
  CHECK(r.err.find(what) != std::string::npos);
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  CHECK_FALSE(fs::exists(out / "results.jsonl"));
}

std::string shell_quoted(const fs::path& p) {
  std::string q = p.string();  // built in place: GCC 12's -Wrestrict misfires on "'" + s + "'"
  q.insert(q.begin(), '\'');
  q.push_back('\'');
  return q;
}

}  // namespace

TEST_CASE("merge: refuses what would be silently partial, and --allow-partial lists exactly the missing flights", "[batch]") {
  const Archive& a = archive500();
  const fs::path s1 = scratch_dir("merge-shard1"), s2 = scratch_dir("merge-shard2");
  lever::BatchOptions o = options(a.dir, s1, 2);
  o.shard = lever::parse_shard("1/2");
  run_in_process(o);
  o.outdir = s2;
  o.shard = lever::parse_shard("2/2");
  run_in_process(o);
  // The flights of shard 2, from the archive itself (not from the code under test's records).
  std::vector<std::string> second;
  for (const auto& e : fs::recursive_directory_iterator(a.dir)) {
    if (!e.is_regular_file()) continue;
    const std::string rel = e.path().lexically_relative(a.dir).generic_string();
    if (lever::shard_of(rel, 2) == 2) second.push_back(rel);
  }
  std::sort(second.begin(), second.end());
  REQUIRE(second.size() > 200);

  SECTION("a missing shard") { check_refused(shell_quoted(s1), "shard 2/2", "missing"); }
  SECTION("a shard twice, even under another spelling of its folder") {
    check_refused(shell_quoted(s1) + " " + shell_quoted(s2) + " " + shell_quoted(s1.string() + "/."), s1.string() + "/.", "given twice");
  }
  SECTION("a shard of another count") {
    check_refused(shell_quoted(s1) + " " + shell_quoted(s2) + " " + shell_quoted(reference500()), reference500().string(), "another count");
  }
  SECTION("a shard of another archive") {
    const fs::path other = scratch_dir("merge-other-archive");
    fs::create_directories(other / "in");
    fs::copy_file(a.good[0], other / "in" / "one.csv");
    lever::BatchOptions p = options(other / "in", other / "out", 1);
    p.shard = lever::parse_shard("2/2");
    run_in_process(p);
    check_refused(shell_quoted(s1) + " " + shell_quoted(other / "out"), (other / "out").string(), "another archive");
  }
  SECTION("a folder that is no batch output") { check_refused(shell_quoted(s1) + " " + shell_quoted(a.dir), a.dir.string(), "no shard.json"); }
  SECTION("a flight in two folders") {
    // One of shard 1's result lines, under another spelling of the archive, slipped into shard 2.
    const fs::path s2b = scratch_dir("merge-shard2-overlap");
    fs::copy(s2, s2b, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
    std::string line = slurp(s1 / "results.jsonl");
    line = line.substr(0, line.find('\n') + 1);
    const std::string rel = json::parse(line)["rel"];
    std::ofstream(s2b / "results.jsonl", std::ios::app) << line;
    check_refused(shell_quoted(s1) + " " + shell_quoted(s2b), (s2b / "results.jsonl").string(), rel);
  }
  SECTION("an unfinished shard, and --allow-partial") {
    // Shard 2 stopped after some of its flights: its done.json is gone and results are missing.
    const fs::path s2u = scratch_dir("merge-shard2-unfinished");
    fs::copy(s2, s2u, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
    fs::remove(s2u / "done.json");
    const std::string text = slurp(s2 / "results.jsonl");
    std::size_t cut = 0;
    for (int k = 0; k < 100; ++k) cut = text.find('\n', cut) + 1;
    write_text(s2u / "results.jsonl", text.substr(0, cut));
    check_refused(shell_quoted(s1) + " " + shell_quoted(s2u), s2u.string(), "shard 2/2 did not finish");

    const fs::path partial = scratch_dir("merge-partial");
    const lever::test::CommandResult r =
        run_tool("lever-fit", "merge " + shell_quoted(s1) + " " + shell_quoted(s2u) + " -o " + shell_quoted(partial) + " --allow-partial");
    CHECK(r.exit_code == lever::kExitSomeFailed);
    std::vector<std::string> listed;
    std::istringstream lines(r.err);
    for (std::string l; std::getline(lines, l);) {
      const std::string prefix = "lever-fit merge: missing ";
      if (l.rfind(prefix, 0) == 0) listed.push_back(l.substr(prefix.size()));
    }
    // Exactly the flights of shard 2 after the first 100 of its sorted results.
    std::vector<std::string> expected;
    for (std::size_t k = 100; k < second.size(); ++k) expected.push_back(second[k] + " (shard 2/2)");
    CHECK(listed == expected);
    CHECK(read_jsonl(partial / "results.jsonl").size() == 500 - expected.size());
    CHECK_FALSE(fs::exists(partial / "done.json"));  // a partial merge is not a finished folder
    check_refused(shell_quoted(partial), partial.string(), "did not finish");
  }
  SECTION("--allow-partial with a shard missing lists all of its flights") {
    const fs::path partial = scratch_dir("merge-partial-missing");
    const lever::test::CommandResult r =
        run_tool("lever-fit", "merge " + shell_quoted(s1) + " -o " + shell_quoted(partial) + " --allow-partial");
    CHECK(r.exit_code == lever::kExitSomeFailed);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == static_cast<long>(second.size()) + 1);
    CHECK(r.err.find("missing " + second.back() + " (shard 2/2)\n") != std::string::npos);
  }
}

TEST_CASE("batch: manifest with rockets and labels, --diagnose, bad invocations", "[batch]") {
  const Archive& a = archive500();
  const fs::path dir = scratch_dir("batch-manifest");
  // Relative paths against the manifest's folder; one rocket file, one preset, one from the CSV.
  fs::create_directories(dir / "data");
  fs::copy_file(a.good[0], dir / "data" / "one.csv");
  fs::copy_file(a.good[1], dir / "data" / "two.csv");
  fs::copy_file(a.good[2], dir / "data" / "three.csv");
  fs::copy_file(std::string(LEVER_SOURCE_DIR) + "/datasets/gem8.toml", dir / "gem8-copy.toml");
  write_text(dir / "list.csv",
             "# archive of three\npath,rocket,flight\ndata/one.csv,gem8-copy.toml,first\n\"data/two.csv\",gem8,\n"
             "data/three.csv,,third\n");
  const fs::path out = dir / "out";
  lever::BatchOptions o = options(dir / "list.csv", out, 2);
  o.diagnose = true;
  const lever::BatchStats s = run_in_process(o);
  CHECK(s.total == 3);
  CHECK(s.ok == 3);
  const std::vector<json> lines = read_jsonl(out / "results.jsonl");
  REQUIRE(lines.size() == 3);
  const std::string base = dir.lexically_normal().generic_string();
  CHECK(lines[0]["path"] == base + "/data/one.csv");
  CHECK(lines[0]["rel"] == "data/one.csv");
  CHECK(lines[0]["flight"] == "first");
  CHECK(lines[0]["rocket"] == base + "/gem8-copy.toml");
  CHECK(lines[0]["report"]["rocket"]["source"] == base + "/gem8-copy.toml");
  CHECK(lines[2]["path"] == base + "/data/two.csv");
  CHECK(lines[2]["rocket"] == "gem8");
  CHECK(lines[1]["path"] == base + "/data/three.csv");
  CHECK(lines[1]["flight"] == "third");
  CHECK(lines[1]["rocket"] == "gem8");  // from the CSV's `# rocket:` line
  for (const json& l : lines) {
    REQUIRE(l["diagnose"].is_object());
    CHECK(l["diagnose"]["effects_found"].is_array());
    const std::string verdict = l["diagnose"]["verdict"];
    CHECK((verdict == "complete" || verdict == "explained" || verdict == "unexplained"));
    CHECK(l["diagnose"]["diagnosis"]["schema"] == "lever-fit-diagnose/3");
    CHECK(l["diagnose"]["diagnosis"]["verdict"] == verdict);
    CHECK(l["diagnose"]["diagnosis"]["effects_found"] == l["diagnose"]["effects_found"]);
  }
  // The diagnosis is the very object `lever-fit diagnose FILE --json` prints.
  for (const std::size_t k : {std::size_t{1}, std::size_t{2}}) {
    const std::string path = lines[k]["path"];
    const lever::test::CommandResult d = run_tool("lever-fit", "diagnose '" + path + "' --rocket gem8 --json");
    REQUIRE(d.exit_code == 0);
    CHECK(json::parse(d.out) == lines[k]["diagnose"]["diagnosis"]);
  }
  // The rocket is part of the settings by its fingerprint (every field of the Rocket): a
  // changed field refits the flights of that rocket only; a changed comment changes nothing.
  o.resume = true;
  const std::string toml = slurp(dir / "gem8-copy.toml");
  write_text(dir / "gem8-copy.toml", toml + "\n# touched\n");
  const lever::BatchStats same = run_in_process(o);
  CHECK(same.fitted == 0);
  CHECK(same.reused == 3);
  write_text(dir / "gem8-copy.toml", replace_first(toml, "mass_kg = 64.35", "mass_kg = 64.36"));
  const lever::BatchStats t = run_in_process(o);
  CHECK(t.fitted == 1);
  CHECK(t.reused == 2);
  const std::vector<json> refitted = read_jsonl(out / "results.jsonl");
  CHECK(refitted[0]["settings"] != lines[0]["settings"]);
  CHECK(refitted[2]["settings"] == lines[2]["settings"]);

  // Bad manifests and invocations.
  write_text(dir / "bad.csv", "path,rocket,colour\nx.csv,gem8,red\n");
  lever::test::CommandResult r = run_tool("lever-fit", "batch '" + (dir / "bad.csv").string() + "' -o '" + (dir / "o2").string() + "'");
  CHECK(r.exit_code == 3);
  CHECK(r.err.find("unknown manifest column 'colour'") != std::string::npos);
  r = run_tool("lever-fit", "batch '" + (dir / "nowhere").string() + "' -o '" + (dir / "o2").string() + "'");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("no such file or folder") != std::string::npos);
  r = run_tool("lever-fit", "batch '" + a.dir.string() + "' -o '" + (dir / "o2").string() + "' --shard 3/2");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("--shard") != std::string::npos);
  r = run_tool("lever-fit", "batch '" + a.dir.string() + "'");
  CHECK(r.exit_code == 2);
  r = run_tool("lever-fit", "batch --help");
  CHECK(r.exit_code == 0);
  CHECK(r.out.find("--resume") != std::string::npos);
}
