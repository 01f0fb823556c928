#pragma once
// The one way a message quotes its input (a CSV cell, a manifest column, a flag's text): what
// is not printable UTF-8 becomes \xNN, so a file of random bytes cannot write binary to the
// terminal, and a long quote is cut with "..." so a message stays one readable line.

#include <cstddef>
#include <string>
#include <string_view>

namespace lever {

/// Characters of a quote kept before it is cut.
inline constexpr std::size_t kQuoteMaxChars = 60;

/// `text` with every byte that is not part of printable UTF-8 (control characters, C1
/// controls, invalid or overlong sequences, surrogates) written as \xNN, and a backslash as
/// \\ only where it would read as such an escape; printable UTF-8 is kept as it is.
std::string printable(std::string_view text);

/// printable(text) in single quotes, the first `max_chars` characters of it and "..." when
/// it is longer: 'abc', 'bad\x01', '\xe2\x96' (a cut UTF-8 sequence).
std::string quote_input(std::string_view text, std::size_t max_chars = kQuoteMaxChars);

}  // namespace lever
