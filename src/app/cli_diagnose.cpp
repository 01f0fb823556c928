// `lever-fit diagnose`: argument handling only; the work is diagnose_flight, the views are in
// report/diagnosis_report.
#include "lever/app/cli_diagnose.hpp"

#include <algorithm>
#include <cmath>
#include <ostream>
#include <sstream>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "lever/app/cli_fit.hpp"
#include "lever/errors.hpp"
#include "lever/estimation/detection.hpp"
#include "lever/report/plot_session.hpp"
#include "lever/io/lever_csv.hpp"

namespace lever {

int run_diagnose_command(int argc, char** argv, std::ostream& out, std::ostream& err) {
  CLI::App app{"lever-fit diagnose: fit the base two-body model, locate where model and data disagree, name the\n"
               "missing physical effect from the catalog, add it and show the gap shrink (docs/diagnose.md).",
               "lever-fit diagnose"};
  std::string data_path, rocket_flag, plot_path, effects_text;
  bool json = false, drop_before_eog = false;
  double significance = 0.01;
  int max_effects = 3;
  double noise_mrad = 0.0;
  app.add_option("data", data_path, "optical-lever samples, lever-csv v1")->required();
  app.add_option("--rocket", rocket_flag, "rocket preset (gem7, gem8) or rocket TOML; default: the CSV's '# rocket:'");
  app.add_flag("--json", json, "print the result as JSON (schema lever-fit-diagnose/1)");
  app.add_option("--plot", plot_path, "before/after figure: FILE.png or FILE.svg");
  std::string catalog;
  for (const EffectInfo& e : effect_catalog()) {
    if (!catalog.empty()) catalog += ',';
    catalog += e.name;
  }
  app.add_option("--effects", effects_text, "candidate effects, comma-separated (default all: " + catalog + ")");
  app.add_option("--significance", significance, "test level of each selection round (0 < level < 1)")
      ->capture_default_str();
  app.add_option("--max-effects", max_effects, "at most this many effects are added")->capture_default_str();
  app.add_option("--noise-mrad", noise_mrad,
                 "the lever's noise sigma when known [mrad]: the verdict then also tests the residual against it");
  app.add_flag("--drop-before-eog", drop_before_eog, "drop samples before t_eog instead of rejecting the file");
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    out << app.help();
    return kExitOk;
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) {
      out << app.help();
      return kExitOk;
    }
    print_error(err, std::string(e.what()) + " (see lever-fit diagnose --help)");
    return kExitUsage;
  }

  DiagnoseOptions options;
  if (!(significance > 0.0 && significance < 1.0)) {
    print_error(err, fmt::format("--significance must be between 0 and 1 (got {})", significance));
    return kExitUsage;
  }
  if (max_effects < 0 || max_effects > kNumEffects) {
    print_error(err, fmt::format("--max-effects must be 0..{} (got {})", kNumEffects, max_effects));
    return kExitUsage;
  }
  if (!(noise_mrad >= 0.0) || !std::isfinite(noise_mrad)) {
    print_error(err, fmt::format("--noise-mrad must be >= 0 (got {})", noise_mrad));
    return kExitUsage;
  }
  options.significance = significance;
  options.max_effects = max_effects;
  options.noise_mrad = noise_mrad;
  if (!effects_text.empty()) {
    std::stringstream ss(effects_text);
    std::string name;
    while (std::getline(ss, name, ',')) {
      const auto e = effect_from_name(name);
      if (!e) {
        print_error(err, fmt::format("--effects: unknown effect '{}' (known: {})", name, catalog));
        return kExitUsage;
      }
      options.candidates.push_back(*e);
    }
  }
  if (!plot_path.empty()) {
    if (!plot_format_supported(plot_path)) {
      print_error(err, fmt::format("--plot: {}: unsupported format (use a .png or .svg file name)", plot_path));
      return kExitUsage;
    }
  }

  try {
    ReadOptions ropt;
    ropt.drop_before_eog = drop_before_eog;
    const LeverRecord record = read_lever_csv(data_path, ropt);
    const Rocket rocket = rocket_for_record(rocket_flag, record.rocket_ref, data_path);
    const DiagnoseResult result = diagnose_flight(record, rocket, options);
    const std::vector<DetectionLimit> limits = detection_limits_after(rocket, result.samples_used, result, options);
    const std::string text = json ? diagnosis_json(result, data_path, rocket.name, significance, limits).dump(2) + "\n"
                                  : format_diagnosis(result, data_path, rocket.name, significance, limits);
    if (!plot_path.empty()) write_diagnosis_plot(plot_path, rocket, select_samples(record), result);
    out << text;
    out.flush();
    return kExitOk;
  } catch (const InputError& e) {
    print_error(err, e.what());
    return kExitInput;
  } catch (const FitError& e) {
    print_error(err, fmt::format("{}: fit failed: {}", data_path, e.what()));
    return kExitFit;
  } catch (const std::exception& e) {
    print_error(err, fmt::format("{}: {}", data_path, e.what()));
    return kExitFit;
  }
}

}  // namespace lever
