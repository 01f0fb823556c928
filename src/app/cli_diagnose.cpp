// `lever-fit diagnose`: argument handling only; the work is diagnose_flight, the views are in
// report/diagnosis_report.
#include "lever/app/cli_diagnose.hpp"

#include <algorithm>
#include <cmath>
#include <ostream>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "lever/app/cli_args.hpp"
#include "lever/app/cli_fit.hpp"
#include "lever/app/exit_status.hpp"
#include "lever/errors.hpp"
#include "lever/estimation/detection.hpp"
#include "lever/estimation/discrepancy.hpp"
#include "lever/report/html.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/report/plot_session.hpp"
#include "lever/io/lever_csv.hpp"

namespace lever {

namespace {

/// The flags of the workflow as DiagnoseOptions; UsageError names the flag.
DiagnoseOptions diagnose_options(double significance, int max_effects, double noise_mrad,
                                 const std::string& effects_text) {
  if (!(significance > 0.0 && significance < 1.0))
    throw UsageError(fmt::format("--significance must be between 0 and 1 (got {})", significance));
  if (max_effects < 0 || max_effects > effect_count())
    throw UsageError(fmt::format("--max-effects must be 0..{} (got {})", effect_count(), max_effects));
  if (!(noise_mrad >= 0.0) || !std::isfinite(noise_mrad))
    throw UsageError(fmt::format("--noise-mrad must be >= 0 (got {})", noise_mrad));
  DiagnoseOptions options;
  options.significance = significance;
  options.max_effects = max_effects;
  options.noise_mrad = noise_mrad;
  if (!effects_text.empty()) options.candidates = parse_effect_list(effects_text, "--effects");
  return options;
}

}  // namespace

int run_diagnose_command(int argc, char** argv, std::ostream& out, std::ostream& err) {
  CLI::App app{"lever-fit diagnose: fit the base two-body model, locate where model and data disagree, name the\n"
               "missing physical effect from the catalog, add it and show the gap shrink (docs/diagnose.md).",
               "lever-fit diagnose"};
  std::string data_path, rocket_flag, plot_path, html_path, effects_text;
  bool json = false, drop_before_eog = false;
  double significance = 0.01;
  int max_effects = 3;
  double noise_mrad = 0.0;
  app.add_option("data", data_path, "optical-lever samples, lever-csv v1")->required();
  app.add_option("--rocket", rocket_flag, "rocket preset (gem7, gem8) or rocket TOML; default: the CSV's '# rocket:'");
  app.add_flag("--json", json, "print the result as JSON (schema lever-fit-diagnose/3)");
  app.add_option("--plot", plot_path, "before/after figure: FILE.png or FILE.svg");
  app.add_option("--html", html_path,
                 "write the diagnosis as one self-contained HTML page to FILE (verdict, steps, the figure; "
                 "docs/html.md)");
  app.add_option("--effects", effects_text, "candidate effects, comma-separated (default all: " + effect_names() + ")");
  app.add_option("--significance", significance, "test level of each selection round (0 < level < 1)")
      ->capture_default_str();
  app.add_option("--max-effects", max_effects, "at most this many effects are added")->capture_default_str();
  app.add_option("--noise-mrad", noise_mrad,
                 "the lever's noise sigma when known [mrad]: the verdict then also tests the residual against it");
  app.add_flag("--drop-before-eog", drop_before_eog, "drop samples before t_eog instead of rejecting the file");
  GoalFlags goal;
  add_goal_flags(app, goal);
  if (const auto status = parse_arguments(app, argc, argv, out, err, "lever-fit diagnose")) return *status;

  try {
    DiagnoseOptions options = diagnose_options(significance, max_effects, noise_mrad, effects_text);
    check_goal_flags(goal);
    if (!plot_path.empty()) check_plot_flag(plot_path);
    ReadOptions ropt;
    ropt.drop_before_eog = drop_before_eog;
    ropt.keep_unordered_times = true;  // the data-quality checks report and handle them
    const LeverRecord record = read_lever_csv(data_path, ropt);
    const Rocket rocket = rocket_for_record(rocket_flag, record.rocket_ref, data_path);
    options.goal = goal_spec(goal, rocket);
    const DiagnoseResult result = diagnose_flight(record, rocket, options);
    const std::vector<DetectionLimit> limits = detection_limits_after(rocket, result.samples_used, result, options);
    const std::string text = json ? diagnosis_json(result, data_path, rocket.name, significance, limits).dump(2) + "\n"
                                  : format_diagnosis(result, data_path, rocket.name, significance, limits);
    if (!plot_path.empty()) {
      try {
        write_diagnosis_plot(plot_path, rocket, select_samples(record), result);
      } catch (const std::exception& e) {
        throw UsageError(fmt::format("--plot: {}", e.what()));
      }
    }
    if (!html_path.empty()) {
      write_flag_file(html_path, [&] {
        return diagnosis_html(result, rocket, select_samples(record), data_path, significance, limits);
      });
    }
    out << text;
    out.flush();
    return kExitOk;
  } catch (...) {
    return report_current_exception(err, data_path);
  }
}

}  // namespace lever
