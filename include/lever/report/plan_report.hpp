#pragma once
// The views of a plan (estimation/plan.hpp): the text `lever-fit plan` prints and the JSON
// "lever-fit-plan/1" (docs/json-schema.md). The figure is write_plan_plot.

#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "lever/estimation/plan.hpp"

namespace lever {

std::string format_plan(const PlanResult& plan);
nlohmann::ordered_json plan_json(const PlanResult& plan);

/// The sweep curves (sigma(|omega'|) and the detection limit against each swept quantity,
/// with the target line), PNG or SVG by extension.
void write_plan_plot(const std::filesystem::path& path, const PlanResult& plan);

}  // namespace lever
