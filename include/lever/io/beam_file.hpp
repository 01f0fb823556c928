// Beam v1 TOML files (docs/modal-model.md section M7), next to the rocket file.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "lever/model/modal_model.hpp"

namespace lever {

/// Parse and validate beam v1 TOML text; `source` names it in error messages (InputError with
/// the line of the bad value).
Beam parse_beam_toml(std::string_view text, const std::string& source);
Beam load_beam_file(const std::filesystem::path& path);
/// The beam as beam v1 TOML; `comment` (may be multi-line) is written as leading # lines.
std::string format_beam_toml(const Beam& beam, std::string_view comment);

}  // namespace lever
