// docs/formats.md's examples, read out of the document at test time: each fenced block is
// loaded by the real readers and must give the outcome the document states next to it (the
// samples, the rocket, or the exact error line). A block without a tag, or a tag this file
// does not check, fails: the document cannot hold an example no test reads.
#include <catch2/catch.hpp>

#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "lever/errors.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/rocket_factors.hpp"

namespace {

struct Example {
  std::string language;  ///< csv, toml, text
  std::string tag;       ///< e.g. accepted:plain
  std::string text;      ///< the block's lines, each ending in '\n'
  int line = 0;          ///< of the opening fence in the document
};

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

const std::string kDoc = std::string(LEVER_SOURCE_DIR) + "/docs/formats.md";

std::vector<Example> examples() {
  std::istringstream doc(slurp(kDoc));
  std::vector<Example> out;
  Example* open = nullptr;
  int n = 0;
  for (std::string line; std::getline(doc, line);) {
    ++n;
    if (line.rfind("```", 0) == 0) {
      if (open != nullptr) {
        open = nullptr;
        continue;
      }
      Example e;
      e.line = n;
      std::istringstream info(line.substr(3));
      info >> e.language >> e.tag;
      out.push_back(e);
      open = &out.back();
      continue;
    }
    if (open != nullptr) open->text += line + "\n";
  }
  REQUIRE(open == nullptr);  // every fence is closed
  return out;
}

std::map<std::string, Example> by_tag() {
  std::map<std::string, Example> tags;
  for (const Example& e : examples()) {
    INFO("docs/formats.md:" << e.line << ": ```" << e.language << " " << e.tag);
    CHECK_FALSE(e.tag.empty());
    CHECK(tags.emplace(e.tag, e).second);  // each tag once
  }
  return tags;
}

std::string trimmed(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

/// The error line reading `text` gives (as `lever-fit` prints it after "lever-fit: ").
std::string csv_error(const std::string& text) {
  try {
    lever::parse_lever_csv(text, "example.csv");
  } catch (const lever::InputError& e) {
    return e.what();
  }
  return "(accepted)";
}

std::string toml_error(const std::string& text) {
  try {
    lever::parse_rocket_toml(text, "example.toml");
  } catch (const lever::InputError& e) {
    return e.what();
  }
  return "(accepted)";
}

/// The samples of the plain example, as the document states them in its words.
void check_plain_samples(const lever::LeverRecord& r) {
  CHECK(r.pitch.time_ms == std::vector<double>{0.0, 8.0});
  CHECK(r.pitch.value_mrad == std::vector<double>{0.872, -0.90});
  CHECK(r.yaw.time_ms == std::vector<double>{0.0, 4.0});
  CHECK(r.yaw.value_mrad == std::vector<double>{0.195, 0.61});
  CHECK(r.flight == "GEM8-run-3");
  CHECK(r.rocket_ref == "gem8");
  CHECK(r.t_eog_ms == 0.0);
  REQUIRE(r.metadata.size() == 4);
  CHECK(r.metadata[3] == std::pair<std::string, std::string>{"note", "bias-corrected"});
  CHECK(r.unknown_keys.empty());
}

std::string with_crlf(const std::string& text) {
  std::string out;
  for (const char c : text) {
    if (c == '\n') out += '\r';
    out += c;
  }
  return out;
}

}  // namespace

TEST_CASE("docs/formats.md: every example is one this test reads", "[formats_doc]") {
  const std::set<std::string> checked{
      "accepted:plain",       "accepted:units",
      "accepted:semicolon-decimal-comma", "accepted:tab-quoted-header",
      "accepted:padded-quoted",           "refused:space-separated",
      "error:space-separated",            "refused:decimal-comma-in-comma-file",
      "error:decimal-comma-in-comma-file", "refused:two-decimal-marks",
      "error:two-decimal-marks",          "refused:thousands-separator",
      "error:thousands-separator",        "refused:mixed-delimiters",
      "error:mixed-delimiters",           "refused:misspelt-column",
      "error:misspelt-column",            "refused:plain-comment",
      "error:plain-comment",              "rocket:gem8",
      "rocket:tolerance",                 "refused:negative-mass",
      "error:negative-mass",              "error:copied-record"};
  std::set<std::string> found;
  for (const auto& [tag, e] : by_tag()) found.insert(tag);
  CHECK(found == checked);
}

TEST_CASE("docs/formats.md: the accepted CSV examples hold the samples stated", "[formats_doc][csv]") {
  const std::map<std::string, Example> tags = by_tag();
  const lever::LeverRecord plain = lever::parse_lever_csv(tags.at("accepted:plain").text, "example.csv");
  check_plain_samples(plain);

  // Seconds, degrees and radians: 0.0112 and 0.0350 degree are 0.195477 and 0.610865 mrad.
  const lever::LeverRecord units = lever::parse_lever_csv(tags.at("accepted:units").text, "example.csv");
  CHECK(units.pitch.time_ms == std::vector<double>{0.0});
  REQUIRE(units.pitch.value_mrad.size() == 1);
  CHECK(units.pitch.value_mrad[0] == Approx(0.872).epsilon(1e-12));
  REQUIRE(units.yaw.time_ms.size() == 2);
  CHECK(units.yaw.time_ms[1] == Approx(4.0).epsilon(1e-12));
  CHECK(units.yaw.value_mrad[0] == Approx(0.195477).epsilon(2e-6));
  CHECK(units.yaw.value_mrad[1] == Approx(0.610865).epsilon(2e-6));

  // The dialects: the same samples, bit for bit, and the dialect the rules name.
  struct Dialect {
    const char* tag;
    char delimiter;
    char decimal_mark;
    bool crlf;
  };
  for (const Dialect& d : {Dialect{"accepted:semicolon-decimal-comma", ';', ',', false},
                           Dialect{"accepted:tab-quoted-header", '\t', '.', false},
                           Dialect{"accepted:padded-quoted", ',', ',', true}}) {
    INFO(d.tag);
    const std::string& text = tags.at(d.tag).text;
    const lever::LeverRecord r = lever::parse_lever_csv(d.crlf ? with_crlf(text) : text, "example.csv");
    check_plain_samples(r);
    CHECK(r.delimiter == d.delimiter);
    CHECK(r.decimal_mark == d.decimal_mark);
  }
  // The tab example really is separated by tabs (an editor could have turned them to spaces).
  CHECK(tags.at("accepted:tab-quoted-header").text.find("\"time_ms\"\t\"pitch_mrad\"\t\"yaw_mrad\"\n") !=
        std::string::npos);
}

TEST_CASE("docs/formats.md: each refused example gets exactly the error line shown", "[formats_doc][reject]") {
  const std::map<std::string, Example> tags = by_tag();
  for (const auto& [tag, e] : tags) {
    if (tag.rfind("refused:", 0) != 0) continue;
    const std::string name = tag.substr(8);
    INFO("docs/formats.md:" << e.line << ": " << tag);
    REQUIRE(tags.count("error:" + name) == 1);
    const std::string expected = trimmed(tags.at("error:" + name).text);
    if (e.language == "csv") {
      CHECK(csv_error(e.text) == expected);
    } else {
      REQUIRE(e.language == "toml");
      CHECK(toml_error(e.text) == expected);
    }
  }
}

TEST_CASE("docs/formats.md: the rocket examples are the GEM 8 preset and its file", "[formats_doc][rocket]") {
  const std::map<std::string, Example> tags = by_tag();
  const std::string& gem8_text = tags.at("rocket:gem8").text;
  CHECK(gem8_text == slurp(std::string(LEVER_SOURCE_DIR) + "/datasets/gem8.toml"));
  const lever::Rocket doc = lever::parse_rocket_toml(gem8_text, "example.toml");
  const lever::Rocket preset = lever::rocket_preset("gem8");
  for (const lever::Rocket* r : {&doc, &preset}) {
    CHECK(r->body1.mass_kg == 50.51);
    CHECK(r->body1.transverse_inertia_kg_m2 == 14.837);
    CHECK(r->body2.l_m == -0.3354);
    CHECK(r->stiffness_N_m_per_rad == 1.491e6);
    CHECK(r->damping_N_m_s_per_rad == 13.56);
    CHECK(r->thrust_N == 46720.0);
    CHECK(r->spin_rate_rad_s == 188.4956);
  }
  CHECK(doc.body2.mass_kg == preset.body2.mass_kg);
  CHECK(doc.body1.axial_inertia_kg_m2 == preset.body1.axial_inertia_kg_m2);
  CHECK(doc.body1.r_m == preset.body1.r_m);

  // Integers are numbers; the tolerance table sets the two factors it names, the rest 0.
  const lever::Rocket tol = lever::parse_rocket_toml(tags.at("rocket:tolerance").text, "example.toml");
  CHECK(tol.stiffness_N_m_per_rad == 1.491e6);
  CHECK(tol.thrust_N == 46720.0);
  for (std::size_t i = 0; i < tol.tolerance.size(); ++i) {
    const std::string& factor = lever::rocket_factor_names()[i];
    INFO(factor);
    const double expected = factor == "joint_stiffness" ? 0.05 : factor == "body2_transverse_inertia" ? 0.02 : 0.0;
    CHECK(tol.tolerance[i] == expected);
  }
}

TEST_CASE("docs/formats.md: a copied record's rocket error is the one shown", "[formats_doc][rocket]") {
  const std::map<std::string, Example> tags = by_tag();
  try {
    lever::rocket_for_record("", "../gem8.toml", "copied/lever.csv");
    FAIL("copied/../gem8.toml resolved");
  } catch (const lever::InputError& e) {
    CHECK(e.what() == trimmed(tags.at("error:copied-record").text));
    CHECK(e.file() == "copied/lever.csv");
  }
}

TEST_CASE("README: every document it points to is in the repository", "[formats_doc][readme]") {
  const std::string readme = slurp(std::string(LEVER_SOURCE_DIR) + "/README.md");
  REQUIRE_FALSE(readme.empty());
  CHECK(readme.find("docs/formats.md") != std::string::npos);
  // A path out of the repository (../x, /work/..., a URL) is no link a reader of the repository can follow.
  for (const char* outside : {"../", "](/", "http://", "https://", "shared/spec"}) {
    INFO(outside);
    CHECK(readme.find(outside) == std::string::npos);
  }
  // Every docs/NAME.md and markdown link target it names exists.
  std::size_t at = 0;
  while ((at = readme.find("docs/", at)) != std::string::npos) {
    std::size_t end = at;
    while (end < readme.size() && (std::isalnum(static_cast<unsigned char>(readme[end])) || readme[end] == '/' ||
                                   readme[end] == '-' || readme[end] == '_' || readme[end] == '.'))
      ++end;
    std::string path = readme.substr(at, end - at);
    while (!path.empty() && path.back() == '.') path.pop_back();  // a sentence's full stop
    INFO(path);
    CHECK(std::filesystem::exists(std::filesystem::path(LEVER_SOURCE_DIR) / path));
    at = end;
  }
}
