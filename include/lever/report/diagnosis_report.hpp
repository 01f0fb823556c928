#pragma once
// The views of one diagnosis (docs/diagnose.md): text report, JSON and the before/after plot,
// all made from the typed DiagnoseResult of estimation/discrepancy.hpp.

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "lever/estimation/detection.hpp"
#include "lever/estimation/diagnosis.hpp"

namespace lever {

/// The readable report: residual diagnostics, the candidate tests, one row per step, the
/// verdict (what is left and where when unexplained; look-alikes) and the mallaunch rate.
/// With `limits` (detection_limits_after), also what the record could not have seen.
std::string format_diagnosis(const DiagnoseResult& result, const std::string& data_path,
                             const std::string& rocket_name, double significance,
                             const std::vector<DetectionLimit>& limits = {});

/// The verdict in one sentence, the headline of the page and of the figure: "complete: ...",
/// "explained by ...", or "unexplained: a line at 246.7 Hz in pitch and yaw; ...; the final
/// residual fails: lines, noise" (what is left, then the tests it fails).
std::string verdict_sentence(const DiagnoseResult& result);

/// The parameters a step added, "name = value +- sigma unit, ..." (`plus_minus` between value
/// and sigma: "+-" in the table, "±" on a page); `none` for the base step; the outliers' count.
std::string step_parameters_text(const DiagnoseStep& step, const DiagnoseResult& result, const char* plus_minus,
                                 const char* none);

/// Why a covered model is reached by the headline's sigma: in words for the text and the page
/// ("not named, fits as well"), and as JSON `covered_models[].reason` ("unseen").
std::string cover_reason_words(CoverReason reason);
std::string cover_reason_key(CoverReason reason);

/// The same as JSON, schema "lever-fit-diagnose/3" (docs/diagnose.md, section JSON).
/// With `limits`, a `detection_limits` object (detection_limits_json).
nlohmann::ordered_json diagnosis_json(const DiagnoseResult& result, const std::string& data_path,
                                      const std::string& rocket_name, double significance,
                                      const std::vector<DetectionLimit>& limits = {});

/// {effect: {parameter, unit, value, best_direction_value[, note]}}: the JSON of detection
/// limits, shared by diagnose and plan (docs/json-schema.md). Non-finite values are null.
nlohmann::ordered_json detection_limits_json(const std::vector<DetectionLimit>& limits);

/// Before/after figure: data, base and final model, residuals of both (PLplot, .png/.svg).
void write_diagnosis_plot(const std::filesystem::path& path, const Rocket& rocket, const FitSamples& samples,
                          const DiagnoseResult& result);

}  // namespace lever
