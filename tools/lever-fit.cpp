// lever-fit: fit the two-body model to optical-lever data. Parses the command line (CLI11)
// and hands over to the library (lever/cli_fit.hpp); `lever-fit WORD ...` runs a subcommand.
#include <iostream>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "lever/app/cli_fit.hpp"
#include "lever/errors.hpp"

namespace {
template <typename T>
void copy_if_given(const CLI::Option* opt, const T& value, std::optional<T>& target) {
  if (opt->count() > 0) target = value;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc > 1) {
    if (const lever::Subcommand* sub = lever::find_subcommand(argv[1])) {
      return lever::run_subcommand(*sub, argc - 1, argv + 1, std::cout, std::cerr);
    }
  }

  CLI::App app{
      "lever-fit: estimate the end-of-guidance nose angles and rates and the thrust misalignment of a\n"
      "spinning rocket from optical-lever data with the two-body model, and the vibration-induced\n"
      "mallaunch rate omega' = C (dTheta_n0, dPsi_n0).",
      "lever-fit"};
  app.footer(lever::fit_help_footer());
  app.get_formatter()->column_width(34);

  lever::FitCommand cmd;
  double t_max = 0.0, pitch_noise = 0.0, yaw_noise = 0.0;
  app.add_option("data", cmd.data_path,
                 "optical-lever samples, lever-csv v1 (time_ms|time_s, pitch_*, yaw_* in mrad|rad|deg)");
  app.add_option("--rocket", cmd.rocket,
                 "rocket: preset name (gem7, gem8) or rocket v1 TOML file; default: the CSV's '# rocket:' line "
                 "(a path there is relative to the CSV's folder)");
  app.add_option("--method", cmd.method,
                 "least-squares (default), graphical (the paper's first approach, automatic), or both side by side");
  app.add_option("--fix", cmd.fix,
                 "hold a parameter at a value, NAME=VALUE, repeatable; names and units: theta_n0, psi_n0 [mrad], "
                 "theta_rate_n0, psi_rate_n0 [mrad/s], alpha_y, alpha_z [mrad]")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  app.add_option("--loss", cmd.loss,
                 "robust loss per sample: huber:S or cauchy:S with S the residual scale in mrad (e.g. huber:0.3); "
                 "default none (least squares)");
  const CLI::Option* o_tmax = app.add_option(
      "--t-max-ms", t_max, "fit window: use only samples with time - t_eog <= T [ms]; default the whole record");
  const CLI::Option* o_pn = app.add_option(
      "--pitch-noise-mrad", pitch_noise,
      "pitch noise 1-sigma [mrad] for the weights; default: estimated from the residuals of a first fit");
  const CLI::Option* o_yn = app.add_option(
      "--yaw-noise-mrad", yaw_noise,
      "yaw noise 1-sigma [mrad] for the weights; default: estimated from the residuals of a first fit");
  app.add_flag("--drop-before-eog", cmd.drop_before_eog,
               "drop samples before t_eog (not free flight) instead of rejecting the file");
  app.add_option("--max-samples", cmd.max_samples,
                 "refuse records with more samples per channel than N (default 200000), and files larger than "
                 "160 bytes per such sample, before spending memory on them")
      ->check(CLI::PositiveNumber);
  app.add_flag("--json", cmd.json, "print the report as JSON, schema lever-fit/3 (docs/json-schema.md)");
  app.add_option("--residuals", cmd.residuals_path,
                 "write residuals (data minus model) to FILE.csv: time_ms,pitch_residual_mrad,yaw_residual_mrad");
  app.add_option("--plot", cmd.plot_path,
                 "write a figure (data, model curves, residual panels) to FILE.png or FILE.svg");
  app.add_option("--html", cmd.html_path,
                 "write the report as one self-contained HTML page to FILE (header, estimates, mallaunch rate, "
                 "warnings, the figure inline; docs/html.md)");
  app.add_flag("--print-rocket", cmd.print_rocket,
               "print the rocket's inputs, derived quantities, modes and C factor (with --rocket and no data file: "
               "only that)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::cout << app.help();
    return lever::kExitOk;
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) {
      std::cout << app.help();
      return lever::kExitOk;
    }
    lever::print_error(std::cerr, std::string(e.what()) + " (see lever-fit --help)");
    return lever::kExitUsage;
  }
  copy_if_given(o_tmax, t_max, cmd.t_max_ms);
  copy_if_given(o_pn, pitch_noise, cmd.pitch_noise_mrad);
  copy_if_given(o_yn, yaw_noise, cmd.yaw_noise_mrad);
  return lever::run_fit(cmd, std::cout, std::cerr);
}
