// Edit distance and "did you mean": distances counted by hand, and which typos get a word.
#include <catch2/catch.hpp>

#include <string>
#include <vector>

#include "lever/nearest_word.hpp"

TEST_CASE("edit distance counts insertions, deletions, substitutions and swaps of neighbours", "[nearest_word]") {
  CHECK(lever::edit_distance("", "") == 0);
  CHECK(lever::edit_distance("", "abc") == 3);
  CHECK(lever::edit_distance("json", "json") == 0);
  CHECK(lever::edit_distance("jsn", "json") == 1);        // one insertion
  CHECK(lever::edit_distance("diagnos", "diagnose") == 1);
  CHECK(lever::edit_distance("mrege", "merge") == 1);     // one swap, not two substitutions
  CHECK(lever::edit_distance("kitten", "sitting") == 3);  // k->s, e->i, +g
  CHECK(lever::edit_distance("abc", "ca") == 3);          // optimal string alignment: no edit of a swapped pair
  CHECK(lever::edit_distance("time_ms", "Time_ms") == 1);
}

TEST_CASE("the nearest word is offered for a typo, not for a different word", "[nearest_word]") {
  const std::vector<std::string> flags{"json", "plot", "rocket", "method", "t-max-ms", "html", "print-rocket"};
  CHECK(lever::nearest_word("jsn", flags) == "json");
  CHECK(lever::nearest_word("JSON", flags) == "json");  // case alone
  CHECK(lever::nearest_word("rockt", flags) == "rocket");
  CHECK(lever::nearest_word("t-max-m", flags) == "t-max-ms");
  CHECK(lever::nearest_word("print-rockets", flags) == "print-rocket");
  CHECK_FALSE(lever::nearest_word("json", flags));  // a known word needs no suggestion
  CHECK_FALSE(lever::nearest_word("no-such-flag", flags));
  CHECK_FALSE(lever::nearest_word("x", flags));
  CHECK_FALSE(lever::nearest_word("", flags));
  // Short words: two edits reach unrelated words ("plan" -> "plot"), so only one is allowed.
  const std::vector<std::string> words{"diagnose", "batch", "merge", "plan", "pool"};
  CHECK(lever::nearest_word("diagnos", words) == "diagnose");
  CHECK(lever::nearest_word("mrege", words) == "merge");
  CHECK(lever::nearest_word("bach", words) == "batch");
  CHECK(lever::nearest_word("poll", words) == "pool");
  CHECK_FALSE(lever::nearest_word("plot", words));
  CHECK_FALSE(lever::nearest_word("data.csv", words));
  CHECK_FALSE(lever::nearest_word("lever.csv", words));
}
