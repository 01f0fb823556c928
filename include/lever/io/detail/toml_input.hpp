#pragma once
// Reading TOML input files (rocket v1, beam) with errors that name file, line and column.
// Internal to the library: the public headers do not expose toml++.
#include <string>
#include <string_view>

#include <toml++/toml.h>

namespace lever::detail {

/// InputError at the first place where toml++ 3.3 would misbehave on the text (src/io/toml_guard.cpp
/// says where and why): non-ASCII outside strings and comments, or right after a backslash of a
/// multi-line basic string, and a table header that does not start with a key.
void check_toml_characters(std::string_view text, const std::string& source);

/// Parse TOML text (after check_toml_characters); InputError at the parser's line and column when it is not valid TOML.
toml::table parse_toml(std::string_view text, const std::string& source);

}  // namespace lever::detail
