#pragma once
// The views of a record's data quality (docs/quality.md), shared by the fit and diagnose
// reports: a text block, the JSON `data_quality` array and `data_quality_handling` object, and
// an HTML section. They only format the typed DataQuality.

#include <string>

#include <nlohmann/json.hpp>

#include "lever/estimation/plausibility.hpp"

namespace lever {

/// "Data quality" block for the text reports ("" when there is no finding), ends with a newline.
std::string format_data_quality(const DataQuality& quality);

/// [{kind, channel, t_ms, n, detail, excluded, effect}] (docs/json-schema.md).
nlohmann::ordered_json data_quality_json(const DataQuality& quality);

/// {excluded, before, after, before_note} with before/after {total_rate_mrad_s, sigma_mrad_s}
/// (null when absent), or null when no handling was applied.
nlohmann::ordered_json data_quality_handling_json(const DataQuality& quality);

/// An HTML <section> with the findings table and the headline before and after ("" when none).
std::string data_quality_html(const DataQuality& quality);

/// The verdict's clause about the data ("" when nothing was found): for an unexplained
/// residual the finding that may account for it; otherwise the handling applied.
std::string data_quality_clause(const DataQuality& quality, bool unexplained);

}  // namespace lever
