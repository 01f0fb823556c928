// Shared by the rocket v1 loader (rocket_file.cpp) and the beam loader (modal_model.cpp).
#include "lever/io/detail/toml_input.hpp"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <system_error>

#include <fmt/format.h>

#include "lever/errors.hpp"

namespace lever::detail {

std::string read_text_file(const std::filesystem::path& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw InputError(path.string(), 0, 0, "cannot read file: is a directory");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), 0, 0, fmt::format("cannot read file: {}", std::strerror(errno)));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw InputError(path.string(), 0, 0, "cannot read file: read error");
  return text.str();
}

toml::table parse_toml(std::string_view text, const std::string& source) {
  check_toml_characters(text, source);
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    const auto& begin = e.source().begin;
    throw InputError(source, static_cast<int>(begin.line), static_cast<int>(begin.column),
                     fmt::format("invalid TOML: {}", e.description()));
  }
}

}  // namespace lever::detail
