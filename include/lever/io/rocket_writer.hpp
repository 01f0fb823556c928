#pragma once
// A rocket as rocket v1 TOML text (formats.md section 2, with the optional [tolerance] table
// of docs/tolerances.md): what `lever-fit pool --write-rocket` writes. Numbers are written in
// their shortest round-trip form, so that reading the text back gives the same doubles.

#include <string>

#include "lever/model/rocket.hpp"

namespace lever {

/// The rocket's TOML text; `comment` (may be empty) becomes '#' lines at the top.
std::string rocket_toml(const Rocket& rocket, const std::string& comment = {});

}  // namespace lever
