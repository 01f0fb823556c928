#pragma once
// Test helper: is every byte printable ASCII (or a newline, when allowed) or part of a
// well-formed UTF-8 sequence? Decoded here from the standard's table, independently of
// lever::quote_input, which the tests check with it.
#include <cstddef>
#include <string>

inline bool printable_text(const std::string& s, bool allow_newline = false) {
  for (std::size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      if ((c < 0x20 && !(allow_newline && c == '\n')) || c == 0x7F) return false;
      ++i;
      continue;
    }
    const std::size_t n = c >= 0xF0 ? 4 : c >= 0xE0 ? 3 : 2;
    if (c < 0xC2 || c > 0xF4 || i + n > s.size()) return false;
    for (std::size_t k = 1; k < n; ++k)
      if ((static_cast<unsigned char>(s[i + k]) & 0xC0) != 0x80) return false;
    i += n;
  }
  return true;
}
