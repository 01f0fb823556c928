// The TOML reader's character guard (io/toml_input.cpp): toml++ 3.3 reaches
// __builtin_unreachable() when it asks whether certain non-ASCII characters are whitespace.
// These claims hold the guard to TOML itself: every text with non-ASCII only where TOML allows
// it still parses to the same values, and every other place is refused with its line and
// column before the parser sees it. The same holds for a table header that does not start with
// a key, which toml++ asserts never happens (a debug build aborts; clang assumes it). Under UBSan (tools/test.sh) a case that slipped past the
// guard would stop the run, so the accepted texts double as the check that the parser is safe.
#include <catch2/catch.hpp>

#include <string>
#include <vector>

#include "lever/errors.hpp"
#include "lever/io/detail/toml_input.hpp"

using Catch::Matchers::Contains;
using lever::InputError;
using lever::detail::parse_toml;

namespace {

// One character from each range the parser misclassifies, one beside them, and one of four bytes.
const std::vector<std::string> kCharacters = {"\xC3\xA9" /* U+00E9 */, "\xE3\x80\x81" /* U+3001 */,
                                              "\xEF\xBB\xBE" /* U+FEFE */, "\xE2\x82\xAC" /* U+20AC */,
                                              "\xF0\x9F\x9A\x80" /* U+1F680 */};

InputError refusal(const std::string& text) {
  try {
    (void)parse_toml(text, "t.toml");
  } catch (const InputError& e) {
    return e;
  }
  FAIL("accepted: " << text);
  throw;  // unreachable: FAIL throws
}

}  // namespace

TEST_CASE("the fuzz finding EF BB BE 3F is refused at its place, naming the character", "[toml]") {
  const InputError e = refusal("\xEF\xBB\xBE?");
  CHECK(e.file() == "t.toml");
  CHECK(e.line() == 1);
  CHECK(e.column() == 1);
  CHECK(e.problem() == "invalid TOML: character U+FEFE outside a string or comment");
}

TEST_CASE("non-ASCII in strings, quoted keys and comments reads back unchanged", "[toml]") {
  for (const std::string& ch : kCharacters) {
    const std::string text = "# " + ch + " in a comment\n"
                             "name = \"GEM " + ch + "\" # and " + ch + "\n"
                             "literal = '" + ch + "'\n"
                             "\"" + ch + "\" = 1\n"
                             "a.'" + ch + "' = 2\n"
                             "multi = \"\"\"\n" + ch + "\n\"\"\"\n"
                             "raw = '''" + ch + "'''\n"
                             "[\"t" + ch + "\"]\n"
                             "x = { \"" + ch + "\" = 3 }\n";
    INFO(text);
    const toml::table t = parse_toml(text, "t.toml");
    CHECK(t["name"].value_or(std::string()) == "GEM " + ch);
    CHECK(t["literal"].value_or(std::string()) == ch);
    CHECK(t[ch].value_or(0) == 1);
    CHECK(t["a"][ch].value_or(0) == 2);
    CHECK(t["multi"].value_or(std::string()) == ch + "\n");
    CHECK(t["raw"].value_or(std::string()) == ch);
    CHECK(t["t" + ch]["x"][ch].value_or(0) == 3);
  }
}

TEST_CASE("non-ASCII outside strings and comments is refused at its line and column", "[toml]") {
  // {text before the character, line, column of the character}
  struct Place {
    std::string before;
    std::string after;
    int line;
    int column;
  };
  const std::vector<Place> places = {
      {"", " = 1", 1, 1},           {"a = 1 ", "", 1, 7},          {"[a", "]", 1, 3},
      {"a = [1, ", "]", 1, 9},      {"a = { b = ", " }", 1, 11},   {"a = ", "", 1, 5},
      {"a = \"x\"", "", 1, 8},      {"a = 1\n", "", 2, 1},         {"a.", " = 1", 1, 3},
      {"[a]", "", 1, 4},            {"a = 1979-05-27", "", 1, 15}, {"s = \"\u00E9\" # \u00E9\nb = ", "", 2, 5},
      {"m = \"\"\"x\"\"\"\"\"", "", 1, 14},
      // A quote inside a bare value is part of it: the parser reads the value to its terminator.
      {"r = 0.09\"", "\"", 1, 10},       {"r = 1[\"", "\"]", 1, 8},    {"r = 1=\"", "\"", 1, 8},
      {"r = [1, 2\"", "\"]", 1, 11},    {"r = {a = x'", "'}", 1, 12},
  };
  for (const std::string& ch : kCharacters) {
    for (const Place& p : places) {
      const std::string text = p.before + ch + p.after;
      INFO(text);
      const InputError e = refusal(text);
      CHECK(e.line() == p.line);
      CHECK(e.column() == p.column);
      CHECK_THAT(e.problem(), Contains("outside a string or comment"));
    }
  }
}

TEST_CASE("after a line-ending backslash the refusal names the escape, which reads the same", "[toml]") {
  const InputError e = refusal("a = \"\"\"x \\\n\n   \xC3\xA9t\xC3\xA9\"\"\"");
  CHECK(e.line() == 3);
  CHECK(e.column() == 4);
  CHECK_THAT(e.problem(), Contains("U+00E9 right after a line-ending backslash"));
  CHECK_THAT(e.problem(), Contains("\\u00E9"));
  const toml::table t = parse_toml("a = \"\"\"x \\\n\n   \\u00E9t\xC3\xA9\"\"\"", "t.toml");
  CHECK(t["a"].value_or(std::string()) == "x \xC3\xA9t\xC3\xA9");
  CHECK_THAT(refusal("a = \"\"\"\\\xC3\xA9\"\"\"").problem(), Contains("is not an escape sequence"));
}

TEST_CASE("string boundaries the guard must not misread", "[toml]") {
  // Each text is valid TOML ending in a non-ASCII string value: a guard that lost track of a
  // string's end would see that value as outside a string and refuse it.
  const std::vector<std::string> texts = {
      "a = \"\"\"x\\\n\"\"\"\nb = \"\xC3\xA9\"",        // line-ending backslash right before the close
      "a = \"\"\"x\"\"\"\"\"\nb = \"\xC3\xA9\"",        // content ending in two quotes
      "a = \"\"\"\"x\"\"\"\nb = \"\xC3\xA9\"",          // content starting with a quote
      "a = \"q\\\"\"\nb = \"\xC3\xA9\"",                // escaped quote
      "a = \"\\\\\"\nb = \"\xC3\xA9\"",                 // escaped backslash before the close
      "a = ''''x'''\nb = '\xC3\xA9'",                   // literal multi-line starting with a quote
      "a = 'c:\\'\nb = \"\xC3\xA9\"",                   // no escapes in literal strings
      "a = \"\"\nb = \"\xC3\xA9\"",                     // empty string
      "\xEF\xBB\xBF" "b = \"\xC3\xA9\"",                // byte-order mark
      "a = \"\"\"\\\"\"\"\"\nb = \"\xC3\xA9\"",         // escaped quote before the close
      "a = [\"x\", {c = 'y'}, [\"z\"]]\nb = \"\xC3\xA9\"",  // strings in arrays and inline tables
      "a = { c.\"\xC3\xA9\" = 1 }\nb = \"\xC3\xA9\"",       // a dotted quoted key in an inline table
  };
  for (const std::string& text : texts) {
    INFO(text);
    const toml::table t = parse_toml(text, "t.toml");
    CHECK(t["b"].value_or(std::string()) == "\xC3\xA9");
  }
}

TEST_CASE("bytes that are not UTF-8 outside strings are named as bytes", "[toml]") {
  const InputError e = refusal("a = 1\n  \xFF");
  CHECK(e.line() == 2);
  CHECK(e.column() == 3);
  CHECK(e.problem() == "invalid TOML: byte 0xFF outside a string or comment");
}

TEST_CASE("a table header must start with a key, arrays of a value may start with anything", "[toml]") {
  struct Header {
    std::string text;
    int line;
    int column;
    std::string problem;
  };
  const std::vector<Header> headers = {
      {"[=]", 1, 2, "'='"},
      {"a = 1\n  [ @b]", 2, 5, "'@'"},
      {"[[.x]]", 1, 3, "'.'"},
      {"[\x01joint]", 1, 2, "character U+0001"},
      {"[\nx = 1", 1, 2, "the end of the line"},
      {"a = [\n]\n[{]", 3, 2, "'{'"},
  };
  for (const Header& h : headers) {
    INFO(h.text);
    const InputError e = refusal(h.text);
    CHECK(e.line() == h.line);
    CHECK(e.column() == h.column);
    CHECK(e.problem() == "invalid TOML: a table header starts with a key, not " + h.problem);
  }
  // Brackets at a line start inside a multi-line array or an inline table are values.
  const toml::table t = parse_toml("a = [\n[{ x = 1 }],\n[+1],\n[ [2] ],\n]\n[ \"q\" ]\n[[r]]\n[s-1]\n", "t.toml");
  CHECK(t["a"][0][0]["x"].value_or(0) == 1);
  CHECK(t["a"][1][0].value_or(0) == 1);
  CHECK(t["a"][2][0][0].value_or(0) == 2);
  CHECK(t["q"].is_table());
  CHECK(t["r"].is_array_of_tables());
  CHECK(t["s-1"].is_table());
}

TEST_CASE("an array element cannot start with a closing brace", "[toml]") {
  for (const std::string& text : {std::string("a = [}"), std::string("a = [1, }"), std::string("a = [ # c\n}"),
                                  std::string("x = {a = [}]}")}) {
    INFO(text);
    CHECK(refusal(text).problem() == "invalid TOML: an array element cannot start with '}'");
  }
  CHECK(parse_toml("a = [{}, {b = 1}]\nx = { }", "t.toml")["a"][1]["b"].value_or(0) == 1);
}

TEST_CASE("a date followed by a space and one digit is refused at the digit", "[toml]") {
  for (const std::string& text : {std::string("a = 1979-05-27 0\n"), std::string("a = [1979-05-27 0]")}) {
    INFO(text);
    const InputError e = refusal(text);
    CHECK(e.column() == (text[4] == '[' ? 17 : 16));
    CHECK(e.problem() == "invalid TOML: a date followed by a space and one digit is not a date-time");
  }
  const toml::table t = parse_toml("a = 1979-05-27 07:32:00\nb = 1979-05-27\nc = [1979-05-27, 1]", "t.toml");
  CHECK(t["a"].is_date_time());
  CHECK(t["b"].is_date());
  CHECK(t["c"][1].value_or(0) == 1);
}
