// Command-line tests of lever-fit: they run the built executable with its output sent to
// files and check the exit status, that every error is one line on stderr naming the file
// (and line and column where there is one), that stdout stays empty on failure, and that the
// JSON, residual and plot outputs are what docs/json-schema.md and --help promise.
#include <catch2/catch.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "lever/app/cli_fit.hpp"
#include "printable_text.hpp"

namespace fs = std::filesystem;

namespace {

struct Run {
  int status = -1;
  std::string out, err;
};

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

std::string quote(const std::string& s) {
  std::ostringstream q;
  q << '\'';
  for (char c : s) {
    if (c == '\'') {
      q << "'\\''";
    } else {
      q << c;
    }
  }
  q << '\'';
  return q.str();
}

class Sandbox {
 public:
  Sandbox() {
    static int counter = 0;
    dir_ = fs::temp_directory_path() / ("lever_cli_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    fs::create_directories(dir_);
  }
  ~Sandbox() {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  const fs::path& dir() const { return dir_; }
  fs::path write(const std::string& name, const std::string& text) const {
    const fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << text;
    return p;
  }
  /// Run lever-fit with the arguments (each quoted) from `cwd` (default: the sandbox).
  Run run(const std::vector<std::string>& args, const fs::path& cwd = {}) const {
    const fs::path o = dir_ / "stdout.txt", e = dir_ / "stderr.txt";
    std::ostringstream cmd;
    cmd << "cd " << quote((cwd.empty() ? dir_ : cwd).string()) << " && "
        << quote(std::string(LEVER_BINARY_DIR) + "/lever-fit");
    for (const auto& a : args) cmd << ' ' << quote(a);
    cmd << " >" << quote(o.string()) << " 2>" << quote(e.string());
    const int raw = std::system(cmd.str().c_str());
    Run r;
    r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    r.out = slurp(o);
    r.err = slurp(e);
    return r;
  }

 private:
  fs::path dir_;
};

std::string dataset(const char* name) { return std::string(LEVER_SOURCE_DIR) + "/datasets/" + name; }

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n' ? 1 : 0;
  return n;
}

/// The failure contract: status, empty stdout, one line "lever-fit: ..." containing `needle`.
void check_failure(const Run& r, int status, const std::string& needle) {
  INFO("stderr: " << r.err << "stdout: " << r.out);
  CHECK(r.status == status);
  CHECK(r.out.empty());
  CHECK(lines(r.err) == 1);
  CHECK(r.err.rfind("lever-fit: ", 0) == 0);
  CHECK(r.err.find(needle) != std::string::npos);
}

const char* kGood =
    "# rocket: gem8\n"
    "time_ms,pitch_mrad,yaw_mrad\n";

std::string gem8_rocket_toml(double mass1, double thrust) {
  std::string t = slurp(dataset("gem8.toml"));
  auto replace = [&](const std::string& key, double value) {
    const auto k = t.find(key);
    REQUIRE(k != std::string::npos);
    const auto eol = t.find('\n', k);
    t.replace(k, eol - k, key + " = " + std::to_string(value));
  };
  replace("mass_kg", mass1);  // the first mass_kg is body 1's
  replace("thrust_N", thrust);
  return t;
}

}  // namespace

TEST_CASE("lever-fit: bad input files exit 3 with one line naming file, line and column", "[cli]") {
  Sandbox sb;
  struct Case {
    const char* name;
    std::string text;
    std::string needle;  // part of the message: the file and, where it applies, line:col
  };
  const std::vector<Case> cases = {
      {"empty.csv", "", "empty.csv"},
      {"header_only.csv", "# rocket: gem8\ntime_ms,pitch_mrad,yaw_mrad\n", "header_only.csv"},
      {"unknown_column.csv", "# rocket: gem8\ntime_ms,pitch_mrad,roll_mrad\n0,1,2\n", "unknown_column.csv:2:"},
      {"two_time.csv", "# rocket: gem8\ntime_ms,time_s,pitch_mrad\n0,0,1\n", "two_time.csv:2:"},
      {"unitless.csv", "# rocket: gem8\ntime,pitch_mrad\n0,1\n", "unitless.csv:2:"},
      {"non_numeric.csv", std::string(kGood) + "0,1,2\n1,abc,3\n", "non_numeric.csv:4:2:"},
      {"nan.csv", std::string(kGood) + "0,1,2\n1,nan,3\n", "nan.csv:4:2:"},
      {"inf.csv", std::string(kGood) + "0,1,2\n1,2,inf\n", "inf.csv:4:3:"},
      // Unordered time tags reach the data-quality checks (docs/quality.md), which leave the pair out
      // and name its line; three rows then leave too few samples.
      {"decreasing.csv", std::string(kGood) + "0,1,2\n5,1,2\n3,1,2\n", "ms, line 5)"},
      {"duplicate.csv", std::string(kGood) + "0,1,2\n5,1,2\n5,1,2\n", "ms, line 5)"},
      {"before_eog.csv", "# rocket: gem8\n# t_eog_ms: 10\ntime_ms,pitch_mrad,yaw_mrad\n5,1,2\n10,1,2\n",
       "before_eog.csv:4:"},
      {"five.csv", std::string(kGood) + "0,0.9,0.0\n10,-1.0,0.4\n20,-2.5,\n", "five.csv: "},
      {"no_rocket.csv", "time_ms,pitch_mrad,yaw_mrad\n0,1,2\n", "gem7, gem8"},
      {"missing_rocket_file.csv", "# rocket: nowhere.toml\ntime_ms,pitch_mrad\n0,1\n", "nowhere.toml"},
  };
  for (const Case& c : cases) {
    INFO(c.name);
    sb.write(c.name, c.text);
    check_failure(sb.run({c.name}), 3, c.needle);
  }
  // Fewer samples than free parameters names the parameters the data cannot determine.
  const Run five = sb.run({"five.csv"});
  CHECK(five.err.find("free parameters") != std::string::npos);
  // A missing data file.
  check_failure(sb.run({"does_not_exist.csv"}), 3, "does_not_exist.csv");
}

TEST_CASE("lever-fit: a file of random bytes exits 3 with one printable line, the quoted bytes escaped", "[cli]") {
  Sandbox sb;
  std::mt19937 gen(2021);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int trial = 0; trial < 20; ++trial) {
    std::string bytes(4096, '\0');
    for (char& c : bytes) c = static_cast<char>(byte(gen));
    if (trial % 2 == 1) bytes = "time_ms," + bytes;  // the first column good: the next one is quoted
    sb.write("random.csv", bytes);
    const Run r = sb.run({"random.csv"});
    INFO(r.err);
    CHECK(r.status == 3);
    CHECK(r.out.empty());
    CHECK(lines(r.err) == 1);
    CHECK(printable_text(r.err, /*allow_newline=*/true));
    CHECK(r.err.size() < 400);  // a long quote is cut
  }
  // The issue's example: a UTF-8 block character is kept, a control byte escaped.
  sb.write("block.csv", "time_ms,\xe2\x96\x88" "bad\x01,yaw_mrad\n1,2,3\n");
  const Run r = sb.run({"block.csv"});
  CHECK(r.status == 3);
  CHECK(r.err.find("unknown column '\xe2\x96\x88" "bad\\x01'") != std::string::npos);
}

TEST_CASE("lever-fit: a rocket file with a negative mass exits 3", "[cli]") {
  Sandbox sb;
  sb.write("bad_rocket.toml", gem8_rocket_toml(-50.51, 46720.0));
  sb.write("data.csv", "# rocket: bad_rocket.toml\n" + slurp(dataset("gem8/lever.csv")).substr(slurp(dataset("gem8/lever.csv")).find("time_ms")));
  check_failure(sb.run({"data.csv"}), 3, "bad_rocket.toml");
  check_failure(sb.run({dataset("gem8/lever.csv"), "--rocket", "bad_rocket.toml"}), 3, "bad_rocket.toml");
}

TEST_CASE("lever-fit: bad invocations exit 2", "[cli]") {
  Sandbox sb;
  const std::string data = dataset("gem8/lever.csv");
  check_failure(sb.run({data, "--no-such-flag"}), 2, "--no-such-flag");
  check_failure(sb.run({data, "--method", "newton"}), 2, "--method");
  check_failure(sb.run({data, "--fix", "alpha=1"}), 2, "--fix");
  check_failure(sb.run({data, "--fix", "alpha_z=abc"}), 2, "--fix");
  check_failure(sb.run({data, "--fix", "alpha_z=1", "--fix", "alpha_z=2"}), 2, "twice");
  check_failure(sb.run({data, "--loss", "huber"}), 2, "--loss");
  check_failure(sb.run({data, "--loss", "l1:1"}), 2, "--loss");
  check_failure(sb.run({data, "--t-max-ms", "-5"}), 2, "--t-max-ms");
  check_failure(sb.run({data, "--t-max-ms", "soon"}), 2, "--t-max-ms");
  check_failure(sb.run({data, "--pitch-noise-mrad", "0"}), 2, "--pitch-noise-mrad");
  check_failure(sb.run({data, "--plot", "fit.pdf"}), 2, "--plot");
  check_failure(sb.run({data, "--method", "graphical", "--loss", "huber:0.3"}), 2, "--loss");
  check_failure(sb.run({data, "--residuals", (sb.dir() / "no_dir" / "r.csv").string()}), 2, "--residuals");
  check_failure(sb.run({}), 2, "no data file");
  // A first argument equal to a subcommand word goes to that subcommand (implemented or not):
  // a flag it does not know is a bad invocation there too, not a data file named "diagnose".
  for (const char* word : {"diagnose", "batch", "merge"}) {
    INFO(word);
    const Run r = sb.run({word, "--no-such-flag-for-any-subcommand"});
    CHECK(r.status == 2);
    CHECK(r.out.empty());
    CHECK(lines(r.err) == 1);
    CHECK(r.err.find("diagnose.csv") == std::string::npos);
  }
  // No partial output files either.
  CHECK_FALSE(fs::exists(sb.dir() / "fit.pdf"));
}

TEST_CASE("lever-fit: a fit that cannot identify its parameters exits 4", "[cli]") {
  Sandbox sb;
  sb.write("no_thrust.toml", gem8_rocket_toml(50.51, 0.0));  // misalignment has no effect
  check_failure(sb.run({dataset("gem8/lever.csv"), "--rocket", "no_thrust.toml"}), 4, "alpha_y");
  // Fixing them makes it a valid fit.
  const Run ok = sb.run({dataset("gem8/lever.csv"), "--rocket", "no_thrust.toml", "--fix", "alpha_y=0", "--fix",
                         "alpha_z=0"});
  CHECK(ok.status == 0);
}

TEST_CASE("lever-fit: --json parses and holds the documented keys", "[cli][json]") {
  Sandbox sb;
  const Run r = sb.run({dataset("gem8/lever.csv"), "--json", "--method", "both"});
  INFO(r.err);
  REQUIRE(r.status == 0);
  CHECK(r.err.empty());
  const auto j = nlohmann::json::parse(r.out);
  CHECK(j["schema"] == "lever-fit/3");
  CHECK(j["rocket"]["name"] == "GEM 8");
  CHECK(j["method"] == "both");
  for (const char* k : {"theta_n0_mrad", "psi_n0_mrad", "theta_rate_n0_mrad_s", "psi_rate_n0_mrad_s", "alpha_y_mrad",
                        "alpha_z_mrad"}) {
    INFO(k);
    CHECK(j["estimates"][k]["value"].is_number());
    CHECK(j["estimates"][k]["sigma"].is_number());
  }
  CHECK(j["mallaunch"]["c_factor"].get<double>() == Approx(0.276).margin(0.001));
  CHECK(j["mallaunch"]["rate_mrad_s"]["value"].is_number());
  CHECK(j["mallaunch"]["rate_mrad_s"]["sigma"].is_number());
  // lever-fit/3: the total at EOG from every source; the base model's one source is the vibration.
  CHECK(j["mallaunch"]["total_rate_mrad_s"]["value"] == j["mallaunch"]["rate_mrad_s"]["value"]);
  CHECK(j["mallaunch"]["total_rate_mrad_s"]["sigma"] == j["mallaunch"]["rate_mrad_s"]["sigma"]);
  CHECK(j["mallaunch"]["sources"].size() == 1);
  CHECK(j["mallaunch"]["sources"]["vibration"]["rate_mrad_s"][0] == j["mallaunch"]["pitch_rate_mrad_s"]["value"]);
  CHECK(j["mallaunch"]["precession_share"].get<double>() == Approx(0.27598).margin(0.00001));
  CHECK(j["residuals"]["pitch_rms_mrad"].get<double>() == Approx(0.1).margin(0.03));
  CHECK(j["residuals"]["yaw_rms_mrad"].get<double>() == Approx(0.1).margin(0.03));
  CHECK(j["input"]["path"].get<std::string>().find("lever.csv") != std::string::npos);
  CHECK(j["correlations"]["matrix"].size() == 6);
  CHECK(j["warnings"].is_array());
  // The estimates agree with the README's generating values within 3 sigma.
  CHECK(std::abs(j["estimates"]["theta_rate_n0_mrad_s"]["value"].get<double>() + 387.0) <
        3.0 * j["estimates"]["theta_rate_n0_mrad_s"]["sigma"].get<double>());
}

TEST_CASE("lever-fit: table, --fix, --plot, --residuals, --print-rocket", "[cli]") {
  Sandbox sb;
  const std::string data = dataset("gem8/lever.csv");
  const Run table = sb.run({data});
  REQUIRE(table.status == 0);
  CHECK(table.err.empty());
  CHECK(table.out.find("Mallaunch") != std::string::npos);

  const Run fixed = sb.run({data, "--fix", "alpha_z=3.214", "--json"});
  REQUIRE(fixed.status == 0);
  const auto j = nlohmann::json::parse(fixed.out);
  CHECK(j["estimates"]["alpha_z_mrad"]["value"].get<double>() == 3.214);
  CHECK(j["estimates"]["alpha_z_mrad"]["sigma"].get<double>() == 0.0);
  CHECK(j["estimates"]["alpha_z_mrad"]["fixed"] == true);

  const Run files = sb.run({data, "--method", "both", "--plot", "fit.png", "--residuals", "res.csv"});
  REQUIRE(files.status == 0);
  REQUIRE(fs::exists(sb.dir() / "fit.png"));
  CHECK(fs::file_size(sb.dir() / "fit.png") > 20000);
  CHECK(slurp(sb.dir() / "fit.png").substr(1, 3) == "PNG");
  CHECK(slurp(sb.dir() / "res.csv").find("time_ms,pitch_residual_mrad,yaw_residual_mrad") != std::string::npos);
  const Run svg = sb.run({data, "--plot", "FIT.SVG"});  // the extension in any case
  REQUIRE(svg.status == 0);
  CHECK(slurp(sb.dir() / "FIT.SVG").find("<svg") != std::string::npos);

  const Run pr = sb.run({"--print-rocket", "--rocket", "gem8"});
  REQUIRE(pr.status == 0);
  // C is the momentum factor, as in the fit's table and JSON; the precession share has its own name.
  CHECK(pr.out.find("C = 0.27529") != std::string::npos);
  CHECK(pr.out.find("precession share while the bending lasts is 0.27598") != std::string::npos);
  const Run prd = sb.run({data, "--print-rocket"});
  REQUIRE(prd.status == 0);
  CHECK(prd.out.find("precession") != std::string::npos);
}

TEST_CASE("lever-fit: rocket from the CSV, relative to the CSV's folder, --drop-before-eog, window", "[cli]") {
  Sandbox sb;
  fs::create_directories(sb.dir() / "flight" / "rockets");
  std::ofstream(sb.dir() / "flight" / "rockets" / "r.toml") << slurp(dataset("gem8.toml"));
  const std::string body = slurp(dataset("gem8/lever.csv"));
  const std::string rows = body.substr(body.find("time_ms"));
  std::ofstream(sb.dir() / "flight" / "rec.csv") << "# rocket: rockets/r.toml\n# t_eog_ms: 0.0\n" << rows;
  fs::create_directories(sb.dir() / "elsewhere");
  const Run r = sb.run({(sb.dir() / "flight" / "rec.csv").string(), "--json"}, sb.dir() / "elsewhere");
  INFO(r.err);
  REQUIRE(r.status == 0);
  CHECK(nlohmann::json::parse(r.out)["rocket"]["source"] == "rockets/r.toml");

  // Samples before t_eog: rejected (3) unless dropped; dropped ones are counted.
  std::ofstream(sb.dir() / "early.csv") << "# rocket: gem8\n# t_eog_ms: 5\n" << rows;
  check_failure(sb.run({"early.csv"}), 3, "early.csv:");
  const Run d = sb.run({"early.csv", "--drop-before-eog", "--json"});
  REQUIRE(d.status == 0);
  const auto j = nlohmann::json::parse(d.out);
  CHECK(j["input"]["dropped_before_eog"].get<int>() == 2);  // the row at 0 ms: a pitch and a yaw sample
  const Run w = sb.run({dataset("gem8/lever.csv"), "--t-max-ms", "100", "--json"});
  REQUIRE(w.status == 0);
  CHECK(nlohmann::json::parse(w.out)["fit"]["n_samples"].get<int>() == 25);
}

TEST_CASE("lever-fit: --help explains every flag with units", "[cli]") {
  Sandbox sb;
  const Run h = sb.run({"--help"});
  REQUIRE(h.status == 0);
  for (const char* s : {"--rocket", "--method", "--fix", "--loss", "--t-max-ms", "--pitch-noise-mrad",
                        "--yaw-noise-mrad", "--drop-before-eog", "--json", "--residuals", "--plot", "--print-rocket",
                        "--validate-after-ms", "mrad/s", "[ms]", "diagnose", "batch", "merge", "Exit status"}) {
    INFO(s);
    CHECK(h.out.find(s) != std::string::npos);
  }
}

TEST_CASE("lever-fit: the subcommand table and its not-yet-available entries", "[cli]") {
  // The hook of cli_fit.hpp: the three words are in the table, anything else is a data file.
  for (const char* word : {"diagnose", "batch", "merge"}) CHECK(lever::find_subcommand(word) != nullptr);
  CHECK(lever::find_subcommand("data.csv") == nullptr);
  CHECK(lever::subcommands().size() >= 3);
  // An entry without an implementation answers "not yet available" with status 2.
  const lever::Subcommand pending{"future", "a later subcommand", nullptr};
  std::ostringstream out, err;
  char word[] = "future";
  char* argv[] = {word, nullptr};
  CHECK(lever::run_subcommand(pending, 1, argv, out, err) == 2);
  CHECK(out.str().empty());
  CHECK(err.str() == "lever-fit: subcommand 'future' is not yet available\n");
}

namespace {

/// The shipped GEM 8 record with `# rocket: gem8` (a preset: the copies need no rocket file),
/// its header and rows converted by `cell` (delimiter and decimal mark of a dialect) and its
/// metadata lines padded with `padding`. The conversion is the test's own text edit.
std::string gem8_in_dialect(char delimiter, char decimal_mark, const std::string& padding, bool quote_header) {
  std::istringstream in(slurp(dataset("gem8/lever.csv")));
  std::string out;
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("#", 0) == 0) {
      if (line.rfind("# rocket:", 0) == 0) line = "# rocket: gem8";
      if (line.rfind("# t_eog_ms:", 0) == 0 && decimal_mark == ',') line = "# t_eog_ms: 0,0";
      out += line + padding + "\n";
      continue;
    }
    std::string converted;
    const bool header = line.rfind("time_ms", 0) == 0;
    if (header && quote_header) converted += '"';
    for (const char c : line) {
      if (c == ',') {
        converted += header && quote_header ? std::string("\"") + delimiter + "\"" : std::string(1, delimiter);
      } else if (c == '.') {
        converted += decimal_mark;
      } else {
        converted += c;
      }
    }
    if (header && quote_header) converted += '"';
    out += converted + "\n";
  }
  return out;
}

}  // namespace

TEST_CASE("lever-fit: the semicolon/decimal-comma and the tab file fit as the comma file, to the last digit",
          "[cli][dialect]") {
  Sandbox sb;
  struct Variant {
    const char* folder;
    std::string text;
  };
  const std::vector<Variant> variants{{"comma", gem8_in_dialect(',', '.', "", false)},
                                      {"semicolon", gem8_in_dialect(';', ',', ";;", false)},
                                      {"tab", gem8_in_dialect('\t', '.', "\t\t", true)}};
  REQUIRE(variants[1].text.find("time_ms;pitch_mrad;yaw_mrad\n0,000;0,9342;0,0387\n") != std::string::npos);
  REQUIRE(variants[2].text.find("\"time_ms\"\t\"pitch_mrad\"\t\"yaw_mrad\"\n0.000\t0.9342\t0.0387\n") != std::string::npos);
  std::vector<Run> json, table;
  for (const Variant& v : variants) {
    // The same relative name in each folder: the reports may then differ only by the fit.
    fs::create_directories(sb.dir() / v.folder);
    std::ofstream(sb.dir() / v.folder / "lever.csv", std::ios::binary) << v.text;
    json.push_back(sb.run({"lever.csv", "--json"}, sb.dir() / v.folder));
    table.push_back(sb.run({"lever.csv"}, sb.dir() / v.folder));
  }
  for (std::size_t k = 0; k < variants.size(); ++k) {
    INFO(variants[k].folder << ": " << json[k].err);
    REQUIRE(json[k].status == 0);
    REQUIRE(table[k].status == 0);
    CHECK(json[k].out == json[0].out);    // every printed digit
    CHECK(table[k].out == table[0].out);
  }
  // And the fit is the shipped record's: the same samples as datasets/gem8/lever.csv.
  const Run shipped = sb.run({dataset("gem8/lever.csv"), "--json"});
  REQUIRE(shipped.status == 0);
  CHECK(nlohmann::json::parse(shipped.out)["fit"] == nlohmann::json::parse(json[0].out)["fit"]);
}

TEST_CASE("lever-fit: a copied record whose '# rocket:' path leads nowhere names the CSV and suggests --rocket",
          "[cli][rocket]") {
  Sandbox sb;
  fs::create_directories(sb.dir() / "copied");
  std::ofstream(sb.dir() / "copied" / "lever.csv", std::ios::binary) << slurp(dataset("gem8/lever.csv"));
  const Run r = sb.run({"copied/lever.csv"});
  check_failure(r, 3, "lever-fit: copied/lever.csv: its '# rocket: ../gem8.toml' is no rocket file and no preset");
  CHECK(r.err.find("tried copied/../gem8.toml, relative to the CSV's folder copied") != std::string::npos);
  CHECK(r.err.find("--rocket NAME|FILE (e.g. --rocket gem8)") != std::string::npos);
  // The suggestion works.
  const Run fixed = sb.run({"copied/lever.csv", "--rocket", "gem8", "--json"});
  INFO(fixed.err);
  CHECK(fixed.status == 0);
  // diagnose reads the rocket the same way.
  const Run d = sb.run({"diagnose", "copied/lever.csv"});
  check_failure(d, 3, "copied/lever.csv: its '# rocket: ../gem8.toml'");
}

TEST_CASE("lever-fit: a misspelt flag or subcommand gets 'did you mean', on every command, exit 2", "[cli][typo]") {
  Sandbox sb;
  const std::string data = dataset("gem8/lever.csv");
  const std::string out = (sb.dir() / "out").string();
  struct Case {
    std::vector<std::string> args;
    std::string expected;
  };
  const std::vector<Case> cases{
      {{data, "--jsn"}, "unknown flag '--jsn': did you mean --json? (see lever-fit --help)"},
      {{data, "-json"}, "did you mean --json?"},
      {{data, "--rockt", "gem8"}, "did you mean --rocket?"},
      {{"diagnos", data}, "unknown subcommand 'diagnos': did you mean diagnose? (see lever-fit --help)"},
      {{"bach", sb.dir().string(), "-o", out}, "did you mean batch?"},
      {{"mrege", out, "-o", out}, "did you mean merge?"},
      {{"diagnose", data, "--jsn"}, "unknown flag '--jsn': did you mean --json? (see lever-fit diagnose --help)"},
      {{"batch", sb.dir().string(), "-o", out, "--job", "2"}, "did you mean --jobs? (see lever-fit batch --help)"},
      {{"merge", out, "-o", out, "--allow-partal"}, "did you mean --allow-partial? (see lever-fit merge --help)"},
      {{"pool", sb.dir().string(), "--share", "joint_stiffness", "-o", out, "--no-prior"},
       "did you mean --no-priors? (see lever-fit pool --help)"},
      {{"plan", "--rocket", "gem8", "--rate-hz", "1000", "--jsno"}, "did you mean --json? (see lever-fit plan --help)"},
  };
  for (const Case& c : cases) {
    INFO(c.args[0] << " " << c.args[1]);
    const Run r = sb.run(c.args);
    check_failure(r, 2, c.expected);
    CHECK(r.err.find("not expected") == std::string::npos);
  }
  CHECK_FALSE(fs::exists(out));
  // lever-sim, the other executable, the same way.
  const std::string sim = std::string(LEVER_BINARY_DIR) + "/lever-sim --rocket gem8 --noise-mrd 0.1";
  const std::string err_file = (sb.dir() / "sim.err").string();
  const int raw = std::system((sim + " >/dev/null 2>" + quote(err_file)).c_str());
  REQUIRE(WIFEXITED(raw));
  CHECK(WEXITSTATUS(raw) == 2);
  CHECK(slurp(err_file) ==
        "lever-sim: unknown flag '--noise-mrd': did you mean --noise-mrad? (see lever-sim --help)\n");
  // A data file whose name is near a subcommand's is still a data file.
  std::ofstream(sb.dir() / "diagnos") << slurp(data);
  const Run file = sb.run({"diagnos", "--rocket", "gem8", "--json"});
  INFO(file.err);
  CHECK(file.status == 0);
  // No suggestion when nothing is near: CLI11's own words, as before.
  check_failure(sb.run({data, "--no-such-flag"}), 2, "--no-such-flag");
}

TEST_CASE("lever-fit: --validate-after-ms fits before T, predicts the rest, and refuses a T with no sample on a side",
          "[cli][validation]") {
  Sandbox sb;
  const std::string data = dataset("gem8/lever.csv");
  const Run table = sb.run({data, "--validate-after-ms", "150"});
  INFO(table.err);
  REQUIRE(table.status == 0);
  CHECK(table.out.find("Held-out prediction (fitted to t - t_eog < 150 ms") != std::string::npos);
  const Run js = sb.run({data, "--validate-after-ms", "150", "--json"});
  REQUIRE(js.status == 0);
  const auto j = nlohmann::json::parse(js.out);
  const auto& v = j["validation"];
  CHECK(v["after_ms"] == 150.0);
  // The held-out samples are those the fit did not use: all the file's samples are one or the other.
  const auto all = nlohmann::json::parse(sb.run({data, "--json"}).out);
  const int n_all = all["input"]["pitch_samples"].get<int>() + all["input"]["yaw_samples"].get<int>();
  const int n_fit = j["input"]["pitch_samples"].get<int>() + j["input"]["yaw_samples"].get<int>();
  CHECK(v["n"].get<int>() > 0);
  CHECK(v["n"].get<int>() + n_fit == n_all);
  CHECK(v["ratio"].get<double>() == Approx(v["rms_mrad"].get<double>() / v["noise_mrad"].get<double>()).epsilon(1e-12));
  CHECK(v["expected_ratio"].get<double>() >= 1.0);
  // The simulated record is the model's own: the prediction holds to the noise.
  CHECK(v["ratio"].get<double>() < 2.0 * v["expected_ratio"].get<double>());
  CHECK(all["validation"].is_null());
  check_failure(sb.run({data, "--validate-after-ms", "-5"}), 2, "--validate-after-ms");
  check_failure(sb.run({data, "--validate-after-ms", "0"}), 2, "--validate-after-ms");
  check_failure(sb.run({data, "--validate-after-ms", "5000"}), 2, "no sample at or after it");
  check_failure(sb.run({data, "--validate-after-ms", "5000", "--json"}), 2, "lever.csv");
}
