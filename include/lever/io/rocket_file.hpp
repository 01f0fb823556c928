// Rocket v1 TOML files (formats.md section 2) and the rocket of a record: what
// src/io/rocket_file.cpp writes, declared next to it.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "lever/model/rocket.hpp"

namespace lever {

/// Human-readable table of the inputs and derived quantities, for `--print-rocket`.
std::string describe(const Rocket& rocket);

/// Load and validate a rocket v1 TOML file. Throws InputError (file, line, key).
Rocket load_rocket_file(const std::filesystem::path& path);

/// Parse rocket v1 TOML text; `source` names it in error messages.
Rocket parse_rocket_toml(std::string_view text, const std::string& source);

/// A preset name, else a path (relative paths resolved against base_dir).
Rocket resolve_rocket(const std::string& name_or_path,
                      const std::filesystem::path& base_dir = {});

/// Throws InputError(source, 0, 0, "...key...") at the first value that is not physical:
/// every number finite; positive masses, inertias and radii; transverse inertia not below
/// half the axial one (triangle inequality of a body's principal inertias); d1 > 0, d2 > 0,
/// k > 0, c >= 0; a nonzero spin rate (the closed form is for spinning rockets).
void validate(const Rocket& rocket, const std::string& source);

/// The rocket of an optical-lever record: `rocket_flag` (a preset or a path as given
/// on the command line) when not empty, else the record's `# rocket:` line (a path there is
/// relative to the CSV's folder), else an InputError naming the CSV that lists the presets.
/// `source` (optional) receives the reference used, for messages and reports.
Rocket rocket_for_record(const std::string& rocket_flag, const std::string& rocket_ref,
                         const std::filesystem::path& csv_path, std::string* source = nullptr);

}  // namespace lever
