#pragma once
// "Did you mean": the known word nearest to a misspelt one, by edit distance. Shared by the
// command line (flags, subcommands) and the readers (a CSV header's column names).

#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace lever {

/// Optimal string alignment distance (Levenshtein with adjacent transpositions): the fewest
/// insertions, deletions, substitutions and swaps of two neighbours that turn `a` into `b`.
std::size_t edit_distance(std::string_view a, std::string_view b);

/// The candidate nearest to `word` when it is near enough to be a typo: at most 1 edit for
/// words of up to 4 characters, 2 up to 8, 3 beyond (and never half of the word or more);
/// case differences alone always count as near. Ties go to the earliest candidate; nullopt
/// when none is near or `word` is itself a candidate.
std::optional<std::string> nearest_word(std::string_view word, std::span<const std::string> candidates);

}  // namespace lever
