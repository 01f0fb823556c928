#pragma once
// Reading TOML input files (rocket v1, beam) with errors that name file, line and column.
// Internal to the library: the public headers do not expose toml++.
#include <filesystem>
#include <string>
#include <string_view>

#include <toml++/toml.h>

namespace lever::detail {

/// The whole file as text; InputError (naming the file) when it is a folder or unreadable.
std::string read_text_file(const std::filesystem::path& path);

/// Parse TOML text; InputError at the parser's line and column when it is not valid TOML.
toml::table parse_toml(std::string_view text, const std::string& source);

}  // namespace lever::detail
