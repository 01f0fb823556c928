// lever-csv v1 reader and writer: the shipped files, unit conversion, every rejection with
// its line and column, round trip, metadata.
#include <catch2/catch.hpp>

#include <cmath>
#include <numbers>
#include <sstream>
#include <string>

#include "lever/errors.hpp"
#include "lever/io/lever_csv.hpp"

using Catch::Matchers::Contains;
using lever::InputError;
using lever::LeverRecord;

namespace {

const std::string kGem8Dir = std::string(LEVER_SOURCE_DIR) + "/datasets/gem8";

LeverRecord parse(const std::string& text, const lever::ReadOptions& options = {}) {
  return lever::parse_lever_csv(text, "t.csv", options);
}

/// The InputError that parsing `text` throws (fails the test when none is thrown).
InputError rejection(const std::string& text, const lever::ReadOptions& options = {}) {
  try {
    parse(text, options);
  } catch (const InputError& e) {
    return e;
  }
  FAIL("parse_lever_csv accepted:\n" << text);
  throw std::logic_error("unreachable");
}

/// Checks where a rejection points and that its message names the problem.
void check_rejected(const std::string& text, int line, int column, const std::string& problem_part) {
  INFO("input:\n" << text);
  const InputError e = rejection(text);
  CHECK(e.file() == "t.csv");
  CHECK(e.line() == line);
  CHECK(e.column() == column);
  CHECK_THAT(e.problem(), Contains(problem_part));
}

}  // namespace

TEST_CASE("the shipped GEM 8 files parse", "[csv]") {
  for (const char* name : {"lever.csv", "lever-graphical.csv"}) {
    const LeverRecord r = lever::read_lever_csv(kGem8Dir + "/" + name);
    // datasets/gem8/README.md: 22 pitch and 25 yaw instants, 17 shared, t = 0 among them.
    CHECK(r.pitch.time_ms.size() == 22);
    CHECK(r.yaw.time_ms.size() == 25);
    CHECK(r.rocket_ref == "../gem8.toml");
    CHECK(r.t_eog_ms == 0.0);
    CHECK(r.unknown_keys.empty());
    CHECK(r.pitch.time_ms.front() == 0.0);
    CHECK(r.yaw.time_ms.front() == 0.0);
    CHECK(r.pitch.time_ms.back() <= 200.0);
  }
  const LeverRecord r = lever::read_lever_csv(kGem8Dir + "/lever.csv");
  CHECK(r.flight == "GEM8-lsq-truth");
  CHECK(r.pitch.value_mrad.front() == 0.9342);
  CHECK(r.yaw.time_ms[1] == 6.790);
  CHECK(r.yaw.value_mrad[1] == 0.0788);
  CHECK(r.yaw.line[1] == 7);  // 4 metadata lines, header on line 5, first row on line 6
  CHECK(r.pitch.line[1] == 9);
}

TEST_CASE("formats.md example parses", "[csv]") {
  const LeverRecord r = parse(
      "# flight: GEM8-run-3\n# rocket: gem8\n# t_eog_ms: 0.0\n# note: bias-corrected\n"
      "time_ms,pitch_mrad,yaw_mrad\n0.0,0.872,0.195\n4.0,,0.61\n8.0,-0.90,\n");
  CHECK(r.flight == "GEM8-run-3");
  CHECK(r.rocket_ref == "gem8");
  CHECK(r.pitch.time_ms == std::vector<double>{0.0, 8.0});
  CHECK(r.pitch.value_mrad == std::vector<double>{0.872, -0.90});
  CHECK(r.yaw.time_ms == std::vector<double>{0.0, 4.0});
  CHECK(r.yaw.value_mrad == std::vector<double>{0.195, 0.61});
  CHECK(r.metadata.size() == 4);
}

TEST_CASE("units are converted to ms and mrad", "[csv]") {
  SECTION("seconds and degrees") {
    const LeverRecord r = parse("yaw_deg,time_s,pitch_deg\n1.5,0.004,-0.25\n");
    CHECK(r.yaw.time_ms[0] == Approx(4.0));
    // 1.5 deg = 1.5 * pi / 180 rad = 26.17994 mrad; -0.25 deg = -4.363323 mrad.
    CHECK(r.yaw.value_mrad[0] == Approx(26.17994).epsilon(1e-6));
    CHECK(r.pitch.value_mrad[0] == Approx(-4.363323).epsilon(1e-6));
  }
  SECTION("radians") {
    const LeverRecord r = parse("time_ms,pitch_rad\n2.5,0.0012\n");
    CHECK(r.pitch.value_mrad[0] == Approx(1.2));
    CHECK(r.pitch.time_ms[0] == 2.5);
    CHECK(r.yaw.time_ms.empty());
  }
}

TEST_CASE("CRLF whitespace BOM trailing blank lines and empty rows are accepted", "[csv]") {
  const LeverRecord r = parse(
      "\xEF\xBB\xBF# flight : x \r\n time_ms , yaw_mrad \r\n 0.0 , 1.5 \r\n1.0,\r\n+2.0,\t-3\r\n\r\n\n");
  CHECK(r.flight == "x");
  CHECK(r.yaw.time_ms == std::vector<double>{0.0, 2.0});
  CHECK(r.yaw.value_mrad == std::vector<double>{1.5, -3.0});
  CHECK(r.yaw.line == std::vector<int>{3, 5});
}

TEST_CASE("unknown metadata keys are kept and reported", "[csv]") {
  const LeverRecord r = parse("# camera: B2\n# t_eog_ms: 1.5\n# operator_id: 7\ntime_ms,yaw_mrad\n2,1\n");
  CHECK(r.unknown_keys == std::vector<std::string>{"camera", "operator_id"});
  REQUIRE(r.metadata.size() == 3);
  CHECK(r.metadata[0] == std::pair<std::string, std::string>{"camera", "B2"});
  CHECK(r.metadata[2] == std::pair<std::string, std::string>{"operator_id", "7"});
  CHECK(r.t_eog_ms == 1.5);
}

TEST_CASE("samples before t_eog are rejected or dropped on request", "[csv]") {
  const std::string text = "# t_eog_ms: 0\ntime_ms,pitch_mrad,yaw_mrad\n-4,1,2\n-2,,3\n0,4,5\n";
  check_rejected(text, 3, 1, "before t_eog");
  CHECK_THAT(rejection(text).problem(), Contains("-4.0 ms") && Contains("must be dropped"));
  const LeverRecord r = parse(text, lever::ReadOptions{true});
  CHECK(r.dropped_before_eog == 3);
  CHECK(r.pitch.time_ms == std::vector<double>{0.0});
  CHECK(r.yaw.time_ms == std::vector<double>{0.0});
  // A row without samples before t_eog carries nothing and is no error.
  CHECK_NOTHROW(parse("# t_eog_ms: 10\ntime_ms,yaw_mrad\n5,\n10,1\n"));
}

TEST_CASE("every rejection names the problem with line and column", "[csv][reject]") {
  const std::string header = "time_ms,pitch_mrad,yaw_mrad\n";
  SECTION("file-level") {
    check_rejected("", 1, 1, "empty file");
    check_rejected("\n\n", 1, 1, "empty file");
    check_rejected("# flight: x\n", 1, 1, "no header");
    check_rejected(header, 1, 1, "no data rows after header");
    check_rejected(header + "0,,\n1,,\n", 1, 1, "no samples");
  }
  SECTION("header") {
    check_rejected("time_ms,roll_mrad\n0,1\n", 1, 2,
                   "unknown column 'roll_mrad' (expected time_s|time_ms, pitch_rad|pitch_mrad|pitch_deg, "
                   "yaw_rad|yaw_mrad|yaw_deg)");
    check_rejected("time_ms,pitch\n0,1\n", 1, 2, "column 'pitch' has no unit suffix");
    check_rejected("time_s,yaw_mrad,time_ms\n0,1,2\n", 1, 3, "two time columns");
    check_rejected("time_ms,yaw_mrad,yaw_deg\n0,1,2\n", 1, 3, "two yaw columns");
    check_rejected("pitch_mrad,yaw_mrad\n0,1\n", 1, 1, "no time column");
    check_rejected("time_ms\n0\n", 1, 1, "no angle column");
    check_rejected("time_ms,,yaw_mrad\n0,1,2\n", 1, 2, "empty column name");
    check_rejected("Time_ms,yaw_mrad\n0,1\n", 1, 1, "unknown column 'Time_ms'");
  }
  SECTION("cells") {
    check_rejected(header + "0,1,abc\n", 2, 3, "non-numeric value 'abc' in column yaw_mrad");
    check_rejected(header + "0,1.2.3,1\n", 2, 2, "non-numeric value '1.2.3' in column pitch_mrad");
    check_rejected(header + "0,1 2,1\n", 2, 2, "non-numeric");
    check_rejected(header + "0x10,1,1\n", 2, 1, "non-numeric");
    check_rejected(header + "0,nan,1\n", 2, 2, "NaN/inf not allowed");
    check_rejected(header + "0,1,-inf\n", 2, 3, "NaN/inf not allowed");
    check_rejected(header + "0,1,1e999\n", 2, 3, "out of range");
    check_rejected("time_s,yaw_mrad\n1e306,1\n", 2, 1, "out of range after unit conversion");
    check_rejected(header + "0,1\n", 2, 3, "wrong number of cells");
    check_rejected(header + "0,1,2,3\n", 2, 4, "wrong number of cells");
    check_rejected(header + "0,1,2\n,3,4\n", 3, 1, "a row with no time");
  }
  SECTION("times") {
    check_rejected(header + "0,1,2\n4.0,1,2\n4.0,,2\n", 4, 1,
                   "time 4.0 ms is not after previous 4.0 ms (times must be strictly increasing)");
    check_rejected("yaw_mrad,time_s\n1,0.002\n1,0.001\n", 3, 2, "not after previous");
    check_rejected("# t_eog_ms: 0\n" + header + "-2,1,\n", 3, 1,
                   "sample at -2.0 ms is before t_eog 0.0 ms (not free flight; such samples must be dropped)");
  }
  SECTION("metadata and layout") {
    check_rejected("# t_eog_ms: soon\n" + header + "0,1,2\n", 1, 1, "t_eog_ms is not a number");
    check_rejected("# t_eog_ms: inf\n" + header + "0,1,2\n", 1, 1, "NaN/inf not allowed");
    check_rejected("# just a comment\n" + header + "0,1,2\n", 1, 1, "key: value");
    check_rejected("# Flight: x\n" + header + "0,1,2\n", 1, 1, "not lower snake case");
    check_rejected("# note: a\n# note: b\n" + header + "0,1,2\n", 2, 1, "duplicate metadata key 'note'");
    check_rejected(header + "0,1,2\n\n1,2,3\n", 3, 1, "blank line");
    check_rejected("# flight: x\n\n" + header + "0,1,2\n", 2, 1, "blank line");
    check_rejected(header + "0,1,2\n# note: late\n", 3, 1, "metadata line after the header");
  }
}

TEST_CASE("the message composes file:line:col", "[csv][reject]") {
  CHECK_THROWS_WITH(parse("time_ms,yaw_mrad\n0,abc\n"), "t.csv:2:2: non-numeric value 'abc' in column yaw_mrad");
}

TEST_CASE("an unreadable file names its path", "[csv]") {
  try {
    lever::read_lever_csv(kGem8Dir + "/missing.csv");
    FAIL("read_lever_csv accepted a missing file");
  } catch (const InputError& e) {
    CHECK(e.file() == kGem8Dir + "/missing.csv");
    CHECK(e.line() == 0);
    CHECK_THAT(e.problem(), Contains("cannot read file"));
  }
  CHECK_THROWS_AS(lever::read_lever_csv(kGem8Dir), InputError);
}

TEST_CASE("write then parse preserves samples and metadata", "[csv][write]") {
  const LeverRecord original = lever::read_lever_csv(kGem8Dir + "/lever.csv");
  std::ostringstream out;
  lever::write_lever_csv(out, original);
  const LeverRecord again = parse(out.str());
  CHECK(again.pitch.time_ms == original.pitch.time_ms);
  CHECK(again.pitch.value_mrad == original.pitch.value_mrad);
  CHECK(again.yaw.time_ms == original.yaw.time_ms);
  CHECK(again.yaw.value_mrad == original.yaw.value_mrad);
  CHECK(again.metadata == original.metadata);
  CHECK(again.flight == original.flight);
  CHECK(again.rocket_ref == original.rocket_ref);
  // Documented layout: fixed header, 6 decimals, empty cells for a missing channel.
  CHECK_THAT(out.str(), Contains("time_ms,pitch_mrad,yaw_mrad\n0.000000,0.934200,0.038700\n6.790000,,0.078800\n"));
}

TEST_CASE("write converts units and keeps unknown metadata", "[csv][write]") {
  const LeverRecord original = parse("# t_eog_ms: 1\n# lens: 50mm\ntime_s,pitch_deg\n0.001,1\n0.0025,-2\n");
  std::ostringstream out;
  lever::write_lever_csv(out, original);
  const LeverRecord again = parse(out.str());
  CHECK(again.unknown_keys == std::vector<std::string>{"lens"});
  CHECK(again.t_eog_ms == 1.0);
  REQUIRE(again.pitch.time_ms.size() == 2);
  CHECK(again.pitch.time_ms[1] == Approx(2.5));
  CHECK(again.pitch.value_mrad[0] == Approx(1000.0 * std::numbers::pi / 180.0).margin(1e-6));
}

TEST_CASE("write keeps instants apart that 6 decimals would merge", "[csv][write]") {
  const LeverRecord original = parse("time_ms,yaw_mrad\n1.0000001,1\n1.0000002,2\n");
  std::ostringstream out;
  lever::write_lever_csv(out, original);
  const LeverRecord again = parse(out.str());
  CHECK(again.yaw.time_ms == original.yaw.time_ms);
}

TEST_CASE("write of a record built in code", "[csv][write]") {
  LeverRecord r;
  r.flight = "sim";
  r.t_eog_ms = 0.0;
  r.pitch.time_ms = {0.0, 2.0};
  r.pitch.value_mrad = {1.0, 2.0};
  r.yaw.time_ms = {1.0};
  r.yaw.value_mrad = {3.0};
  std::ostringstream out;
  lever::write_lever_csv(out, r);
  CHECK(out.str() ==
        "# flight: sim\n# t_eog_ms: 0.0\ntime_ms,pitch_mrad,yaw_mrad\n"
        "0.000000,1.000000,\n1.000000,,3.000000\n2.000000,2.000000,\n");
}

namespace {

/// The samples and metadata of two records, compared exactly (bit for bit).
void check_same_record(const LeverRecord& a, const LeverRecord& b) {
  CHECK(a.pitch.time_ms == b.pitch.time_ms);
  CHECK(a.pitch.value_mrad == b.pitch.value_mrad);
  CHECK(a.yaw.time_ms == b.yaw.time_ms);
  CHECK(a.yaw.value_mrad == b.yaw.value_mrad);
  CHECK(a.pitch.line == b.pitch.line);
  CHECK(a.yaw.line == b.yaw.line);
  CHECK(a.flight == b.flight);
  CHECK(a.rocket_ref == b.rocket_ref);
  CHECK(a.t_eog_ms == b.t_eog_ms);
  // The metadata as written, but for t_eog_ms, whose text has the file's decimal mark.
  REQUIRE(a.metadata.size() == b.metadata.size());
  for (std::size_t i = 0; i < a.metadata.size(); ++i) {
    CHECK(a.metadata[i].first == b.metadata[i].first);
    if (a.metadata[i].first != "t_eog_ms") CHECK(a.metadata[i].second == b.metadata[i].second);
  }
}

const char* kPlain =
    "# flight: F-1\n# t_eog_ms: 1.5\n# note: a; b\n"
    "time_ms,pitch_mrad,yaw_mrad\n1.5,0.872,0.195\n4.25,,-0.61\n8.0,-0.90,\n";

}  // namespace

TEST_CASE("a semicolon file with decimal commas reads as the comma file", "[csv][dialect]") {
  const LeverRecord plain = parse(kPlain);
  CHECK(plain.delimiter == ',');
  CHECK(plain.decimal_mark == '.');
  const LeverRecord semi = parse(
      "# flight: F-1;;\n# t_eog_ms: 1,5;;\n# note: a; b;;\n"
      "time_ms;pitch_mrad;yaw_mrad\n1,5;0,872;0,195\n4,25;;-0,61\n8,0;-0,90;\n");
  CHECK(semi.delimiter == ';');
  CHECK(semi.decimal_mark == ',');
  check_same_record(plain, semi);
  // Decimal points in a semicolon file are read too (one mark per file).
  const LeverRecord semi_points = parse(
      "# flight: F-1\n# t_eog_ms: 1.5\n# note: a; b\n"
      "time_ms;pitch_mrad;yaw_mrad\n1.5;0.872;0.195\n4.25;;-0.61\n8.0;-0.90;\n");
  CHECK(semi_points.decimal_mark == '.');
  check_same_record(plain, semi_points);
}

TEST_CASE("a tab file reads as the comma file, with either decimal mark", "[csv][dialect]") {
  const LeverRecord plain = parse(kPlain);
  const LeverRecord tab = parse(
      "# flight: F-1\t\t\n# t_eog_ms: 1.5\n# note: a; b\n"
      "time_ms\tpitch_mrad\tyaw_mrad\n1.5\t0.872\t0.195\n4.25\t\t-0.61\n8.0\t-0.90\t\n");
  CHECK(tab.delimiter == '\t');
  check_same_record(plain, tab);
  const LeverRecord tab_commas = parse(
      "# flight: F-1\n# t_eog_ms: 1,5\n# note: a; b\n"
      "time_ms\tpitch_mrad\tyaw_mrad\n1,5\t0,872\t0,195\n4,25\t\t-0,61\n8,0\t-0,90\t\n");
  CHECK(tab_commas.decimal_mark == ',');
  check_same_record(plain, tab_commas);
}

TEST_CASE("quoted cells, padded and quoted comment lines, empty trailing rows", "[csv][dialect]") {
  const LeverRecord plain = parse(kPlain);
  const LeverRecord quoted = parse(
      "# flight: F-1,,\r\n\"# t_eog_ms: 1.5\",,\r\n\"# note: a; b\" , ,\r\n"
      "\"time_ms\",\"pitch_mrad\", \"yaw_mrad\" \r\n\"1.5\",0.872,\"0.195\"\r\n4.25,,-0.61\r\n8.0,\"-0.90\",\r\n,,\r\n , ,\r\n");
  CHECK(quoted.delimiter == ',');
  check_same_record(plain, quoted);
  // A quoted decimal comma in a comma file: the comma cannot be the delimiter there.
  const LeverRecord quoted_commas = parse(
      "# flight: F-1\n\"# t_eog_ms: 1,5\",,\n# note: a; b\n"
      "time_ms,pitch_mrad,yaw_mrad\n\"1,5\",\"0,872\",\"0,195\"\n\"4,25\",,\"-0,61\"\n\"8,0\",\"-0,90\",\n");
  CHECK(quoted_commas.decimal_mark == ',');
  CHECK(quoted_commas.pitch.value_mrad == plain.pitch.value_mrad);
  CHECK(quoted_commas.yaw.time_ms == plain.yaw.time_ms);
  // A quoted comment keeps its delimiters and its doubled quotes as one.
  const LeverRecord note = parse("\"# note: say \"\"a, b\"\",\",,\ntime_ms,yaw_mrad\n0,1\n");
  CHECK(note.metadata.at(0) == std::pair<std::string, std::string>{"note", "say \"a, b\","});
}

TEST_CASE("a comma file with tabs after its commas is still a comma file", "[csv][dialect]") {
  const LeverRecord r = parse("time_ms,\tpitch_mrad,\tyaw_mrad\n0.0,\t1.5,\t2\n");
  CHECK(r.delimiter == ',');
  CHECK(r.pitch.value_mrad == std::vector<double>{1.5});
  CHECK(r.yaw.value_mrad == std::vector<double>{2.0});
}

TEST_CASE("what the dialects cannot read is refused with the change to make", "[csv][dialect][reject]") {
  check_rejected("time_ms pitch_mrad yaw_mrad\n0 1 2\n", 1, 1, "the columns are separated by spaces; separate them with ','");
  check_rejected("time_ms,pitch_mrad,yaw_mrad\n0,0,0,872,0,195\n", 2, 4,
                 "wrong number of cells: 6 (the header has 3); decimal commas? write decimal points, or separate the "
                 "columns with ';'");
  check_rejected("time_ms;pitch_mrad;yaw_mrad\n0,5;1;2\n1,0;1.5;2\n", 3, 2,
                 "'1.5' has a decimal point but line 2 column 1 has a decimal comma: use one decimal mark");
  check_rejected("# t_eog_ms: 0.5\ntime_ms;pitch_mrad\n1,0;1\n", 3, 1, "line 1 column 1 has a decimal point");
  check_rejected("time_ms;pitch_mrad\n1.004,5;1\n", 2, 1, "without a thousands separator");
  check_rejected("time_ms;pitch_mrad,yaw_mrad\n0;1,2\n", 1, 1,
                 "the header is split at ',' (its first delimiter); separate every column with ','");
  check_rejected("Time_ms,yaw_mrad\n0,1\n", 1, 1, "did you mean 'time_ms'?");
  check_rejected("time_ms,yaw_mrad\n\"0,1\n", 2, 1, "the quoted cell is not closed: end it with '\"'");
  check_rejected("time_ms,yaw_mrad\n\"0\"5,1\n", 2, 1, "text after the closing quote of cell 1");
  check_rejected("\"# note: a\" b,,\ntime_ms,yaw_mrad\n0,1\n", 1, 1, "leave the other cells of the row empty");
  check_rejected("\"# note: a\ntime_ms,yaw_mrad\n0,1\n", 1, 1, "the quoted comment cell is not closed");
  check_rejected("time_ms;yaw_mrad\n0;1\n;\n1;2\n", 3, 1, "empty row (only allowed at the end of the file): delete it");
  check_rejected("time_ms,,yaw_mrad\n0,1,2\n", 1, 2, "delete column 2 (and its cells) or name it");
}

TEST_CASE("peek_metadata reads padded, quoted and BOM-led comment lines", "[csv][dialect]") {
  CHECK(lever::peek_metadata("# rocket: gem8,,\ntime_ms,yaw_mrad\n", "rocket") == "gem8");
  CHECK(lever::peek_metadata("\xEF\xBB\xBF# rocket: gem8;;\n", "rocket") == "gem8");
  CHECK(lever::peek_metadata("\"# rocket: ../r,1.toml\";;\n", "rocket") == "../r,1.toml");
  CHECK(lever::peek_metadata("time_ms,yaw_mrad\n# rocket: gem8\n", "rocket").empty());
}

TEST_CASE("a metadata value ending in a comma is written quoted and reads back", "[csv][write]") {
  LeverRecord r = parse("time_ms,yaw_mrad\n0,1\n");
  r.flight = "run 3, take 2,";
  std::ostringstream out;
  lever::write_lever_csv(out, r);
  CHECK_THAT(out.str(), Contains("\"# flight: run 3, take 2,\"\n"));
  CHECK(parse(out.str()).flight == "run 3, take 2,");
}
