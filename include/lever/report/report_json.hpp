#pragma once
// The JSON text of a report as `lever-fit --json` prints it, written directly (issue 12).

#include <string>

#include "lever/report/report.hpp"

namespace lever {

/// Byte for byte to_json(report).dump(2) + "\n" (with "description" appended to the "rocket"
/// object when given), written in one pass without the nlohmann tree. Throws what dump()
/// throws (nlohmann::json::type_error) for a string that is not UTF-8.
std::string json_text(const Report& report, const std::string* rocket_description = nullptr);

}  // namespace lever
