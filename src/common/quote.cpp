#include "lever/quote.hpp"

#include <cstdint>

namespace lever {
namespace {

// The length of the printable UTF-8 character at the front of `s` (RFC 3629: no overlong
// forms, no surrogates, nothing above U+10FFFF), or 0 when it is none (then its first byte is
// escaped alone and the next byte tried).
std::size_t printable_char(std::string_view s) {
  const auto b = [&](std::size_t i) { return static_cast<std::uint8_t>(s[i]); };
  const std::uint8_t c = b(0);
  if (c < 0x80) return c >= 0x20 && c < 0x7F ? 1 : 0;
  std::size_t n = 0;
  std::uint32_t cp = 0, min = 0;
  if ((c & 0xE0) == 0xC0) n = 2, cp = c & 0x1FU, min = 0x80;
  else if ((c & 0xF0) == 0xE0) n = 3, cp = c & 0x0FU, min = 0x800;
  else if ((c & 0xF8) == 0xF0) n = 4, cp = c & 0x07U, min = 0x10000;
  else return 0;
  if (s.size() < n) return 0;
  for (std::size_t i = 1; i < n; ++i) {
    if ((b(i) & 0xC0) != 0x80) return 0;
    cp = (cp << 6) | (b(i) & 0x3FU);
  }
  if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
  if (cp < 0xA0 || cp == 0x2028 || cp == 0x2029) return 0;  // C1 controls, line separators
  return n;
}

void escape_byte(std::string& out, unsigned char c) {
  static constexpr char kHex[] = "0123456789abcdef";
  out += "\\x";
  out += kHex[c >> 4];
  out += kHex[c & 0xF];
}

// Up to max_chars characters of `text` made printable; `cut` says whether any was left.
std::string printable_prefix(std::string_view text, std::size_t max_chars, bool& cut) {
  std::string out;
  out.reserve(text.size());
  std::size_t chars = 0, i = 0;
  for (; i < text.size() && chars < max_chars; ++chars) {
    const std::size_t n = printable_char(text.substr(i));
    if (n == 0) {
      escape_byte(out, static_cast<unsigned char>(text[i]));
      ++i;
    } else if (text[i] == '\\' && i + 1 < text.size() && text[i + 1] == 'x') {
      out += "\\\\";  // "\x" in the input must not read as an escape
      ++i;
    } else {
      out.append(text.substr(i, n));
      i += n;
    }
  }
  cut = i < text.size();
  return out;
}

}  // namespace

std::string printable(std::string_view text) {
  bool cut = false;
  return printable_prefix(text, text.size(), cut);
}

std::string quote_input(std::string_view text, std::size_t max_chars) {
  bool cut = false;
  std::string body = printable_prefix(text, max_chars, cut);
  return "'" + body + (cut ? "..." : "") + "'";
}

}  // namespace lever
