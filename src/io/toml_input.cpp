// Shared by the rocket v1 loader (rocket_file.cpp) and the beam loader (beam_file.cpp).
#include "lever/io/detail/toml_input.hpp"

#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/quote.hpp"

namespace lever::detail {

toml::table parse_toml(std::string_view text, const std::string& source) {
  check_toml_characters(text, source);
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    const auto& begin = e.source().begin;
    throw InputError(source, static_cast<int>(begin.line), static_cast<int>(begin.column),
                     fmt::format("invalid TOML: {}", printable(e.description())));
  }
}

}  // namespace lever::detail
