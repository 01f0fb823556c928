// quote_input()/printable(): the one way a message quotes input (docs/architecture.md).
#include <cstdint>
#include <random>
#include <string>

#include <catch2/catch.hpp>

#include "lever/quote.hpp"
#include "printable_text.hpp"

using lever::printable;
using lever::quote_input;

TEST_CASE("quote_input keeps printable text and puts it in single quotes", "[quote]") {
  CHECK(quote_input("time_ms") == "'time_ms'");
  CHECK(quote_input("") == "''");
  CHECK(quote_input("Gr\xc3\xb6\xc3\x9f" "e \xe2\x96\x88") == "'Gr\xc3\xb6\xc3\x9f" "e \xe2\x96\x88'");  // UTF-8 kept
}

TEST_CASE("control characters and invalid or cut UTF-8 become hex escapes", "[quote]") {
  CHECK(quote_input("bad\x01") == "'bad\\x01'");
  CHECK(quote_input("a\tb\nc\x7f") == "'a\\x09b\\x0ac\\x7f'");
  CHECK(quote_input("\xe2\x96") == "'\\xe2\\x96'");          // a sequence cut short
  CHECK(quote_input("\xc0\xaf") == "'\\xc0\\xaf'");          // overlong '/'
  CHECK(quote_input("\xed\xa0\x80") == "'\\xed\\xa0\\x80'");  // a surrogate
  CHECK(quote_input("\xc2\x85") == "'\\xc2\\x85'");          // C1 control NEL
  CHECK(quote_input("\xff\xfe") == "'\\xff\\xfe'");
  CHECK(quote_input("C:\\x01") == "'C:\\\\x01'");  // a literal backslash-x cannot pass for an escape
  CHECK(printable("a\x1b[2Jb") == "a\\x1b[2Jb");
}

TEST_CASE("long quotes are cut after kQuoteMaxChars characters with an ellipsis", "[quote]") {
  const std::string long_text(200, 'a');
  CHECK(quote_input(long_text) == "'" + std::string(lever::kQuoteMaxChars, 'a') + "...'");
  CHECK(quote_input(std::string(lever::kQuoteMaxChars, 'b')) == "'" + std::string(lever::kQuoteMaxChars, 'b') + "'");
  CHECK(quote_input("\xe2\x96\x88\xe2\x96\x88\xe2\x96\x88", 2) == "'\xe2\x96\x88\xe2\x96\x88...'");  // whole characters
  CHECK(quote_input("\x01\x02\x03", 2) == "'\\x01\\x02...'");
}

TEST_CASE("random bytes always come out as printable UTF-8", "[quote]") {
  std::mt19937 gen(21);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int trial = 0; trial < 2000; ++trial) {
    std::string s(static_cast<std::size_t>(trial % 97), '\0');
    for (char& c : s) c = static_cast<char>(byte(gen));
    const std::string q = quote_input(s);
    INFO(q);
    CHECK(printable_text(q));
    CHECK(printable_text(printable(s)));
  }
}
