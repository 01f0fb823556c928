#pragma once
// The HTML views (`--html FILE`, docs/html.md): one self-contained page per result, with the
// same numbers as the --json view (each headline number carries its JSON key and exact value,
// shown with the table's rounding), the figures inlined as SVG from the one PlotSession, print
// CSS for A4 and no external resource (no URL, font or script from outside the file).
//
// html:: holds the building blocks every page uses (the batch archive page too).

#include <filesystem>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "lever/estimation/detection.hpp"
#include "lever/estimation/diagnosis.hpp"
#include "lever/estimation/plan.hpp"
#include "lever/report/report.hpp"

namespace lever {

namespace html {

/// Text with &, <, >, " and ' escaped.
std::string escape(std::string_view text);

/// A headline number: <span class="num" data-json="KEY" data-value="EXACT">SHOWN</span>.
/// EXACT is the shortest text that reads back as `value` (the JSON's number); a non-finite
/// value shows "–" and has no data-value.
std::string number(double value, std::string_view shown, std::string_view json_key);

/// The whole document: doctype, the inline style (screen and A4 print), `body`, and with
/// `sortable` the small inline script that sorts a table.sortable by the column clicked.
std::string page(std::string_view title, std::string_view body, bool sortable = false);

/// A figure drawn by `draw` (a write_*_plot to the .svg path it is given, in a temporary
/// folder), inlined: the XML prolog dropped, the size made fluid and every id prefixed with
/// `id` so that two figures of one page never share a glyph or clip id. Throws what `draw`
/// throws, std::runtime_error when the figure cannot be read back.
std::string figure(const std::function<void(const std::filesystem::path&)>& draw, std::string_view id,
                   std::string_view caption);

/// An SVG text as figure() inlines it.
std::string inline_svg(std::string svg, std::string_view id);

/// The detection limits as a table (diagnose and plan pages); `key` is the JSON path of the
/// detection_limits object.
std::string limits_table(const std::vector<DetectionLimit>& limits, std::string_view key);

/// The goal decision as goal_sentence words it, its numbers marked under `key` (the JSON path
/// of the "goal" object).
std::string goal(const GoalAssessment& g, std::string_view key);

/// "lever-fit 0.1.0": the version that made the page.
std::string generator();

}  // namespace html

/// The page of a fit (lever-fit FILE --html): flight header and provenance, estimates with
/// 1-sigma and 95% intervals, the mallaunch rate against the goal with its split by source,
/// the residuals per channel, warnings, and the figure of write_plot.
std::string fit_html(const Report& report);

/// The body of fit_html's page without the document around it (no doctype, style or script),
/// for a host page that has its own: a notebook cell (Python's Fit._repr_html_).
std::string fit_html_fragment(const Report& report);

/// The page of a diagnosis (diagnose --html): the verdict in one sentence first, the gap
/// shrinking step by step, look-alikes, what is unexplained, the detection limits, the
/// mallaunch headline and the figure of write_diagnosis_plot (`record` as it draws it).
std::string diagnosis_html(const DiagnoseResult& result, const Rocket& rocket, const FitSamples& record,
                           const std::string& data_path, double significance,
                           const std::vector<DetectionLimit>& limits);

/// The body of diagnosis_html's page without the document around it (Python's
/// Diagnosis._repr_html_).
std::string diagnosis_html_fragment(const DiagnoseResult& result, const Rocket& rocket, const FitSamples& record,
                                    const std::string& data_path, double significance,
                                    const std::vector<DetectionLimit>& limits);

/// The page of a plan (plan --html): the sigmas and correlations, the detection limits, the
/// sweep table and, with a sweep, the figure of write_plan_plot.
std::string plan_html(const PlanResult& plan);

}  // namespace lever
