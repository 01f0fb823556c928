// Tests of the HTML pages (module report/html, docs/html.md): the numbers on a page are its
// JSON view's, figures are inlined with ids of their own, nothing comes from outside, a
// 100,000-sample record's page stays under 2 MB with every sample fitted, and the commands'
// --html flags write the pages (the batch page with its failed flight's error). What a browser
// makes of the pages is tools/browser_check.py (ctest browser_check).
#include <fmt/format.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <cctype>
#include <optional>
#include <string>
#include <vector>

#include "lever/estimation/fit.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/flight.hpp"
#include "lever/report/html.hpp"
#include "lever/report/report.hpp"
#include "support/run_command.hpp"

using namespace lever;
using lever::test::run_tool;
using lever::test::scratch_dir;
using lever::test::slurp;

namespace {

const TwoBodyModel& gem8() {
  static const TwoBodyModel model(rocket_preset("gem8"));
  return model;
}

std::string gem8_csv() { return std::string(LEVER_SOURCE_DIR) + "/datasets/gem8/lever.csv"; }

Report report_of(const FitSamples& s, const std::string& path) {
  ReportContext ctx;
  ctx.input_path = path;
  ctx.rocket_source = "gem8";
  return make_report(ctx, gem8(), s, fit(gem8(), s), std::nullopt);
}

/// The value at a dotted key ("estimates.theta_n0_mrad.ci95.1") of a JSON document.
const nlohmann::ordered_json& at_key(const nlohmann::ordered_json& doc, const std::string& key) {
  const nlohmann::ordered_json* node = &doc;
  std::size_t pos = 0;
  while (pos <= key.size()) {
    const std::size_t dot = std::min(key.find('.', pos), key.size());
    const std::string part = key.substr(pos, dot - pos);
    node = node->is_array() ? &node->at(std::stoul(part)) : &node->at(part);
    pos = dot + 1;
  }
  return *node;
}

struct MarkedNumber {
  std::string key;
  double value;
  std::string shown;
};

// Read by hand rather than by std::regex: GCC 12's <regex> warns (-Wmaybe-uninitialized, inside
// libstdc++) in the sanitizer build.

/// The text from `from` up to the next `stop`, or nullopt when there is none.
std::optional<std::string> read_until(const std::string& page, std::size_t from, char stop) {
  const std::size_t end = page.find(stop, from);
  if (end == std::string::npos) return std::nullopt;
  return page.substr(from, end - from);
}

/// Every value of the attribute `name="..."`, where `name` starts a word.
std::vector<std::string> attribute_values(const std::string& page, const std::string& name) {
  std::vector<std::string> out;
  const std::string open = name + "=\"";
  for (std::size_t p = page.find(open); p != std::string::npos; p = page.find(open, p + 1)) {
    const bool word_start = p == 0 || !(std::isalnum(static_cast<unsigned char>(page[p - 1])) || page[p - 1] == '_');
    if (!word_start) continue;
    if (const auto v = read_until(page, p + open.size(), '"')) out.push_back(*v);
  }
  return out;
}

/// Every `data-json="KEY" data-value="VALUE">SHOWN<` of the page.
std::vector<MarkedNumber> marked_numbers(const std::string& page) {
  const std::string open = "data-json=\"", between = "\" data-value=\"";
  std::vector<MarkedNumber> out;
  for (std::size_t p = page.find(open); p != std::string::npos; p = page.find(open, p + 1)) {
    const std::size_t k = p + open.size();
    const std::size_t key_end = page.find('"', k);
    if (key_end == std::string::npos || key_end == k || page.compare(key_end, between.size(), between) != 0) continue;
    const std::size_t v = key_end + between.size();
    const std::size_t value_end = page.find('"', v);
    if (value_end == std::string::npos || value_end == v || page.compare(value_end, 2, "\">") != 0) continue;
    const auto shown = read_until(page, value_end + 2, '<');
    if (!shown) continue;
    out.push_back({page.substr(k, key_end - k), std::stod(page.substr(v, value_end - v)), *shown});
  }
  return out;
}

/// The number of decimals a shown value has ("112.4" -> 1).
int decimals(const std::string& shown) {
  const auto dot = shown.find('.');
  return dot == std::string::npos ? 0 : static_cast<int>(shown.size() - dot - 1);
}

}  // namespace

TEST_CASE("fit page: every marked number is the --json number, shown with the table's rounding", "[html]") {
  const Report r = report_of(select_samples(read_lever_csv(gem8_csv())), "lever.csv");
  const std::string page = fit_html(r);
  const nlohmann::ordered_json doc = to_json(r);
  const std::vector<MarkedNumber> numbers = marked_numbers(page);
  REQUIRE(numbers.size() > 30);
  bool rate = false;
  for (const MarkedNumber& n : numbers) {
    INFO(n.key << " = " << n.value << " shown " << n.shown);
    CHECK(n.value == at_key(doc, n.key).get<double>());
    const double half = 0.5 * std::pow(10.0, -decimals(n.shown)) * (1 + 1e-9);
    CHECK(std::abs(std::stod(n.shown) - n.value) <= half);
    rate = rate || n.key == "mallaunch.rate_mrad_s.value";
  }
  CHECK(rate);
  // The table rounds |omega'| to 0.1 mrad/s: the page shows the same text.
  const std::string table = format_table(r);
  const std::string shown = fmt::format("{:.1f}", r.mallaunch().magnitude_mrad_s);
  CHECK(table.find("|omega'|  = " + std::string(8 - shown.size(), ' ') + shown) != std::string::npos);
  CHECK(page.find(">" + shown + "</span>") != std::string::npos);
}

TEST_CASE("fit page: self-contained, one inline SVG figure with ids of its own, A4 print CSS", "[html]") {
  const Report r = report_of(select_samples(read_lever_csv(gem8_csv())), "lever.csv");
  const std::string page = fit_html(r);
  CHECK(page.rfind("<!DOCTYPE html>", 0) == 0);
  CHECK(fit_html(r) == page);  // the same bytes every run
  CHECK(page.find("@page{size:A4") != std::string::npos);
  CHECK(page.find("<?xml") == std::string::npos);
  std::size_t svgs = 0;
  for (std::size_t p = page.find("<svg"); p != std::string::npos; p = page.find("<svg", p + 1)) ++svgs;
  CHECK(svgs == 1);
  // Nothing to fetch: no src, no href to anything but an id of the page, no CSS url() outside.
  CHECK(page.find("src=") == std::string::npos);
  for (const std::string& h : attribute_values(page, "href")) CHECK(h.rfind("#fit-", 0) == 0);
  for (const std::string& id : attribute_values(page, "id")) CHECK(id.rfind("fit", 0) == 0);
}

TEST_CASE("html building blocks: escaping, marked numbers, inlined SVG ids", "[html]") {
  CHECK(html::escape("a<b & \"c\" 'd'>") == "a&lt;b &amp; &quot;c&quot; &#39;d&#39;&gt;");
  CHECK(html::number(0.1, "0.1", "k") == "<span class=\"num\" data-json=\"k\" data-value=\"0.1\">0.1</span>");
  CHECK(html::number(NAN, "nan", "k").find("data-value") == std::string::npos);
  const std::string svg = html::inline_svg(
      "<?xml version=\"1.0\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"1600pt\" height=\"1000pt\" "
      "viewBox=\"0 0 1600 1000\"><defs><g id=\"glyph0-1\"/><clipPath id=\"clip1\"/></defs>"
      "<use xlink:href=\"#glyph0-1\"/><g clip-path=\"url(#clip1)\"/></svg>",
      "f2");
  CHECK(svg.rfind("<svg", 0) == 0);
  CHECK(svg.find("width=") == std::string::npos);
  CHECK(svg.find("viewBox=\"0 0 1600 1000\"") != std::string::npos);
  // Ids renumbered in order of first appearance, references with them.
  CHECK(svg.find("id=\"f2-1\"") != std::string::npos);
  CHECK(svg.find("id=\"f2-2\"") != std::string::npos);
  CHECK(svg.find("href=\"#f2-1\"") != std::string::npos);
  CHECK(svg.find("url(#f2-2)") != std::string::npos);
  CHECK(svg.find("\"#glyph") == std::string::npos);
}

TEST_CASE("a 100,000-sample record: every sample fitted, the page under 2 MB", "[html]") {
  // GEM 8 at the paper's estimates, 400 kHz over 250 ms, 0.1 mrad noise.
  std::vector<double> t_s;
  for (int i = 0; i < 100000; ++i) t_s.push_back(i * 2.5e-6);
  const Params truth = (Params() << 0.93, 0.04, -387.0, 128.5, 0.3, -0.2).finished();
  std::vector<double> p, y;
  model_curves(gem8(), truth, t_s, p, y);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 0.1);
  FitSamples s;
  for (std::size_t i = 0; i < t_s.size(); ++i) {
    s.pitch.t_s.push_back(t_s[i]);
    s.pitch.time_ms.push_back(t_s[i] * 1e3);
    s.pitch.value_mrad.push_back(p[i] + noise(rng));
    s.pitch.line.push_back(0);
    s.yaw.t_s.push_back(t_s[i]);
    s.yaw.time_ms.push_back(t_s[i] * 1e3);
    s.yaw.value_mrad.push_back(y[i] + noise(rng));
    s.yaw.line.push_back(0);
  }
  const Report r = report_of(s, "dense.csv");
  REQUIRE(r.least_squares);
  CHECK(r.least_squares->n_samples == 200000);  // decimated is only what is drawn
  CHECK(r.least_squares->value(kThetaRateN0) == Approx(-387.0).margin(1.0));
  const std::string page = fit_html(r);
  INFO("page bytes " << page.size());
  CHECK(page.size() < 2'000'000);
  CHECK(page.find("<svg") != std::string::npos);
}

TEST_CASE("lever-fit --html, diagnose --html, plan --html write their pages, a bad path is status 2 naming the flag",
          "[html][cli]") {
  const auto dir = scratch_dir("html-cli");
  const std::string fit_page = (dir / "fit.html").string();
  const auto fit = run_tool("lever-fit", gem8_csv() + " --json --html " + fit_page);
  REQUIRE(fit.exit_code == 0);
  const auto doc = nlohmann::ordered_json::parse(fit.out);
  const std::string page = slurp(fit_page);
  CHECK(page.find(fmt::format("data-value=\"{}\"", doc["mallaunch"]["rate_mrad_s"]["value"].get<double>())) !=
        std::string::npos);

  const auto diag = run_tool("lever-fit", "diagnose " + gem8_csv() + " --html " + (dir / "d.html").string());
  REQUIRE(diag.exit_code == 0);
  CHECK(slurp(dir / "d.html").find("class=\"verdict") != std::string::npos);
  const auto plan = run_tool("lever-fit", "plan --sweep rate=200:2000:4 --html " + (dir / "p.html").string());
  REQUIRE(plan.exit_code == 0);
  CHECK(slurp(dir / "p.html").find("<svg") != std::string::npos);

  const auto bad = run_tool("lever-fit", gem8_csv() + " --html " + (dir / "no-such-dir" / "x.html").string());
  CHECK(bad.exit_code == 2);
  CHECK(bad.err.find("--html") != std::string::npos);
  CHECK(bad.out.empty());
}

TEST_CASE("batch --html: every flight in a sortable table, the failed one with its error, linked flight pages",
          "[html][batch]") {
  const auto dir = scratch_dir("html-batch");
  const auto archive = dir / "archive";
  std::filesystem::create_directories(archive);
  for (int i = 0; i < 3; ++i) std::filesystem::copy_file(gem8_csv(), archive / fmt::format("f{}.csv", i));
  // The copies name their rocket relative to the shipped folder: --rocket gives it.
  lever::test::CommandResult run;
  {
    std::ofstream bad(archive / "z-bad.csv");
    bad << "# t_eog_ms: 0\ntime_ms,pitch_mrad,yaw_mrad\n0,1,2\n5,abc,3\n";
  }
  const std::string page = (dir / "archive.html").string();
  run = run_tool("lever-fit", "batch " + archive.string() + " -o " + (dir / "out").string() +
                                  " --rocket gem8 --jobs 2 --progress none --html " + page + " --html-per-flight");
  CHECK(run.exit_code == 5);
  const std::string text = slurp(page);
  CHECK(text.find("table class=\"sortable\"") != std::string::npos);
  CHECK(text.find("<script>") != std::string::npos);
  std::size_t failed_rows = 0, rows = 0;
  for (std::size_t p = text.find("<tr class=\""); p != std::string::npos; p = text.find("<tr class=\"", p + 1)) {
    ++rows;
    failed_rows += text.compare(p, 18, "<tr class=\"failed\"") == 0;
  }
  CHECK(rows == 4);
  CHECK(failed_rows == 1);
  // The error line of results.jsonl, on the page.
  std::ifstream results(dir / "out" / "results.jsonl");
  std::string line, error;
  while (std::getline(results, line)) {
    const auto j = nlohmann::ordered_json::parse(line);
    if (j["status"] == "error") error = j["error"].get<std::string>();
  }
  REQUIRE_FALSE(error.empty());
  CHECK(text.find(html::escape(error)) != std::string::npos);
  std::size_t links = 0;
  for (std::size_t p = text.find("href=\"archive-flights/"); p != std::string::npos;
       p = text.find("href=\"archive-flights/", p + 1))
    ++links;
  CHECK(links == 3);
  CHECK(std::filesystem::exists(dir / "archive-flights" / "0001-f0.html"));

  const auto usage =
      run_tool("lever-fit", "batch " + archive.string() + " -o " + (dir / "out2").string() + " --html-per-flight");
  CHECK(usage.exit_code == 2);
  CHECK(usage.err.find("--html-per-flight") != std::string::npos);
}

TEST_CASE("fit page with a held-out prediction: its numbers are the JSON's validation, the fragment is the page's body",
          "[html][validation]") {
  FlightOptions o;
  o.validate_after_ms = 150.0;
  const Report r = fit_flight_file(gem8_csv(), "", o);
  REQUIRE(r.validation);
  const std::string page = fit_html(r);
  const nlohmann::ordered_json doc = to_json(r);
  int validation_numbers = 0;
  for (const MarkedNumber& n : marked_numbers(page)) {
    INFO(n.key);
    CHECK(n.value == at_key(doc, n.key).get<double>());
    validation_numbers += n.key.rfind("validation.", 0) == 0 ? 1 : 0;
  }
  CHECK(validation_numbers == 4);  // after_ms, rms_mrad, ratio, noise_mrad
  // One writer: the page is the fragment with the document around it.
  const std::string fragment = fit_html_fragment(r);
  CHECK(fragment.rfind("<h1>", 0) == 0);
  CHECK(fragment.find("<!DOCTYPE") == std::string::npos);
  CHECK(page.find(fragment) != std::string::npos);
}
