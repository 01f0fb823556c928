// The lever-fit command (cli_fit.hpp).
#include "lever/app/cli_fit.hpp"
#include "lever/app/cli_args.hpp"
#include "lever/app/cli_batch.hpp"
#include "lever/app/cli_diagnose.hpp"
#include "lever/app/cli_plan.hpp"
#include "lever/app/cli_pool.hpp"
#include "lever/batch/batch.hpp"

#include <array>
#include <cmath>
#include <ostream>
#include <stdexcept>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "lever/app/exit_status.hpp"
#include "lever/errors.hpp"
#include "lever/quote.hpp"
#include "lever/io/atomic_file.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/report/flight.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/estimation/graphical.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/report/html.hpp"
#include "lever/report/plot.hpp"
#include "lever/report/report.hpp"
#include "lever/report/report_json.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

void print_error(std::ostream& err, std::string_view message, std::string_view program) {
  std::string line(message);
  // One line: fold any newline of a nested message.
  std::string folded;
  for (std::size_t i = 0; i < line.size(); ++i) {
    if (line[i] == '\r') continue;
    if (line[i] == '\n') {
      if (i + 1 < line.size()) folded += "; ";
      continue;
    }
    folded += line[i];
  }
  err << program << ": " << folded << '\n';
}

namespace {

[[noreturn]] void usage_error(const std::string& message) { throw UsageError(message); }

Method parse_method(const std::string& text) {
  if (text == "least-squares" || text == "lsq") return Method::kLeastSquares;
  if (text == "graphical") return Method::kGraphical;
  if (text == "both") return Method::kBoth;
  usage_error(fmt::format("--method: unknown method {} (use least-squares, graphical or both)", quote_input(text)));
}

void check_positive(const std::optional<double>& v, const char* flag, const char* unit) {
  if (v && !(std::isfinite(*v) && *v > 0.0)) usage_error(fmt::format("{}: must be a positive number of {} (got {})", flag, unit, *v));
}

std::string rocket_block(const TwoBodyModel& model) {
  std::string out = describe(model.rocket());
  out += "  Modes of the two-body model\n";
  for (const Mode& m : model.modes()) {
    out += fmt::format("    {:<11} body {:8.3f} Hz, inertial {:8.3f} Hz, damping ratio {:.3g}\n", m.kind,
                       m.body_frequency_hz, m.inertial_frequency_hz, m.damping_ratio);
  }
  out += fmt::format("  C = {:.5f} (momentum at EOG; the precession share while the bending lasts is {:.5f}, the paper's "
                     "printed formula gives {:.4f})\n\n",
                     model.momentum_c_factor(), model.precession_share(), model.c_factor_paper_formula());
  return out;
}

TwoBodyModel build_model(const Rocket& rocket, const std::string& source) {
  try {
    return TwoBodyModel(rocket);
  } catch (const ModelError& e) {
    throw InputError(source, 0, 0, e.what());
  }
}

/// The flags of one flight as FlightOptions; every bad flag is a UsageError naming it.
FlightOptions flight_options(const FitCommand& cmd) {
  FlightOptions o;
  o.method = parse_method(cmd.method);
  for (const std::string& f : cmd.fix) {
    std::pair<int, double> fx;
    try {
      fx = parse_fix(f);
    } catch (const std::invalid_argument& e) {
      usage_error(fmt::format("--fix: {}", e.what()));
    }
    auto& slot = o.fit.fixed[static_cast<std::size_t>(fx.first)];
    if (slot) usage_error(fmt::format("--fix: {} is given twice", param_names()[static_cast<std::size_t>(fx.first)]));
    slot = fx.second;
  }
  if (!cmd.loss.empty()) {
    try {
      o.fit.loss = parse_loss(cmd.loss);
    } catch (const std::invalid_argument& e) {
      usage_error(fmt::format("--loss: {}", e.what()));
    }
  }
  check_positive(cmd.t_max_ms, "--t-max-ms", "ms");
  check_positive(cmd.validate_after_ms, "--validate-after-ms", "ms");
  check_positive(cmd.pitch_noise_mrad, "--pitch-noise-mrad", "mrad");
  check_positive(cmd.yaw_noise_mrad, "--yaw-noise-mrad", "mrad");
  o.t_max_ms = cmd.t_max_ms;
  o.validate_after_ms = cmd.validate_after_ms;
  o.fit.pitch_noise_mrad = cmd.pitch_noise_mrad;
  o.fit.yaw_noise_mrad = cmd.yaw_noise_mrad;
  o.read.drop_before_eog = cmd.drop_before_eog;
  o.read.keep_unordered_times = true;  // the data-quality checks report and handle them
  o.read.max_samples_per_channel = cmd.max_samples;
  check_goal_flags(cmd.goal);
  o.goal = cmd.goal;
  if (!cmd.plot_path.empty() && !plot_format_supported(cmd.plot_path)) {
    usage_error(fmt::format("--plot: {}: unsupported format (use a .png or .svg file name)", cmd.plot_path));
  }
  if (o.method == Method::kGraphical && o.fit.loss.kind != LossKind::kSquared) {
    usage_error("--loss applies to the least-squares method only (not to --method graphical)");
  }
  return o;
}

/// The stdout view the flags ask for: the JSON object or the table.
std::string stdout_view(const FitCommand& cmd, const Report& report) {
  if (cmd.json) {
    if (!cmd.print_rocket) return json_text(report);
    const std::string description = describe(report.model->rocket());
    return json_text(report, &description);
  }
  std::string text = cmd.print_rocket ? rocket_block(*report.model) : std::string();
  return text + format_table(report);
}

/// The file views (--residuals, --plot), each written atomically; failures name the flag.
void write_file_views(const FitCommand& cmd, const Report& report) {
  if (!cmd.residuals_path.empty()) {
    try {
      write_file_atomically(cmd.residuals_path, residuals_csv(report));
    } catch (const std::runtime_error& e) {
      usage_error(fmt::format("--residuals: {}", e.what()));
    }
  }
  if (!cmd.plot_path.empty()) {
    try {
      write_plot(cmd.plot_path, report);
    } catch (const std::exception& e) {
      usage_error(fmt::format("--plot: {}", e.what()));
    }
  }
  if (!cmd.html_path.empty()) write_flag_file(cmd.html_path, [&] { return fit_html(report); });
}

int run(const FitCommand& cmd, std::ostream& out) {
  // 1. The invocation (status 2).
  const FlightOptions options = flight_options(cmd);
  if (cmd.data_path.empty()) {
    if (cmd.print_rocket && !cmd.rocket.empty()) {
      out << rocket_block(build_model(resolve_rocket(cmd.rocket), cmd.rocket));
      return kExitOk;
    }
    usage_error("no data file given (usage: lever-fit data.csv [options]; see --help)");
  }
  // 2. Input (status 3) and fit (status 4), then the views; stdout last, so that nothing is
  // printed unless everything succeeded.
  const Report report = fit_flight_file(cmd.data_path, cmd.rocket, options);
  const std::string text = stdout_view(cmd, report);
  write_file_views(cmd, report);
  out << text;
  out.flush();
  return kExitOk;
}

int not_yet_available(int, char** argv, std::ostream&, std::ostream& err) {
  print_error(err, fmt::format("subcommand {} is not yet available", quote_input(argv[0])));
  return kExitUsage;
}

// The subcommand hook: fill in `run` when a subcommand is implemented.
constexpr std::array<Subcommand, 5> kSubcommands = {{
    {"diagnose", "find where model and data disagree and name the missing effect", run_diagnose_command},
    {"batch", "fit many records and tabulate the results", run_batch_command},
    {"merge", "join the outputs of batch shards (lever-fit merge OUTDIR... -o OUT)", run_merge_command},
    {"plan", "predicted uncertainty and detection limits of a proposed sampling", run_plan_command},
    {"pool", "one problem over an archive for the rocket factors its flights share", run_pool_command},
}};

}  // namespace

int run_fit(const FitCommand& command, std::ostream& out, std::ostream& err) {
  try {
    return run(command, out);
  } catch (...) {
    return report_current_exception(err, command.data_path);
  }
}

std::span<const Subcommand> subcommands() { return kSubcommands; }

const Subcommand* find_subcommand(std::string_view word) {
  for (const Subcommand& s : kSubcommands) {
    if (s.name == word) return &s;
  }
  return nullptr;
}

int run_subcommand(const Subcommand& sub, int argc, char** argv, std::ostream& out, std::ostream& err) {
  if (sub.run == nullptr) return not_yet_available(argc, argv, out, err);
  try {
    return sub.run(argc, argv, out, err);
  } catch (...) {
    return report_current_exception(err, sub.name);
  }
}

std::string fit_help_footer() {
  std::string s = "Subcommands (lever-fit WORD ...):\n";
  for (const Subcommand& sub : kSubcommands) {
    s += fmt::format("  {:<10} {}{}\n", sub.name, sub.summary, sub.run ? "" : " (not yet available)");
  }
  s += "\nExit status: 0 fitted; 2 bad invocation; 3 bad input file (CSV, rocket, or fewer samples than free\n"
       "parameters); 4 fit failed or parameters not identifiable; 1 internal error (a bug). Errors are one line\n"
       "on stderr, and nothing is printed on stdout unless the fit succeeds.\n";
  return s;
}

}  // namespace lever
