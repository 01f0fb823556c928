// The lever-fit command (cli_fit.hpp).
#include "lever/app/cli_fit.hpp"
#include "lever/app/cli_diagnose.hpp"
#include "lever/batch/batch.hpp"

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <stdexcept>
#include <system_error>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "lever/errors.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/estimation/graphical.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/report/plot.hpp"
#include "lever/report/report.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

void print_error(std::ostream& err, std::string_view message) {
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
  err << kProgramName << ": " << folded << '\n';
}

namespace {

/// A failure with its exit status; the message already names the file.
struct CommandError {
  int status;
  std::string message;
};

[[noreturn]] void usage_error(const std::string& message) { throw CommandError{kExitUsage, message}; }

Method parse_method(const std::string& text) {
  if (text == "least-squares" || text == "lsq") return Method::kLeastSquares;
  if (text == "graphical") return Method::kGraphical;
  if (text == "both") return Method::kBoth;
  usage_error(fmt::format("--method: unknown method '{}' (use least-squares, graphical or both)", text));
}

void check_positive(const std::optional<double>& v, const char* flag, const char* unit) {
  if (v && !(std::isfinite(*v) && *v > 0.0)) usage_error(fmt::format("{}: must be a positive number of {} (got {})", flag, unit, *v));
}

/// Write text to `path` through a temporary file renamed into place.
void write_text_file(const std::string& path, const std::string& text, const char* flag) {
  const std::filesystem::path target(path);
  std::filesystem::path tmp = target;
  tmp += ".part";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) usage_error(fmt::format("{}: {}: cannot open for writing", flag, path));
    f << text;
    f.flush();
    if (!f) {
      std::error_code ec;
      std::filesystem::remove(tmp, ec);
      usage_error(fmt::format("{}: {}: write error", flag, path));
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, target, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    usage_error(fmt::format("{}: {}: cannot write ({})", flag, path, ec.message()));
  }
}

std::string rocket_block(const TwoBodyModel& model) {
  std::string out = describe(model.rocket());
  out += "  Modes of the two-body model\n";
  for (const Mode& m : model.modes()) {
    out += fmt::format("    {:<11} body {:8.3f} Hz, inertial {:8.3f} Hz, damping ratio {:.3g}\n", m.kind,
                       m.body_frequency_hz, m.inertial_frequency_hz, m.damping_ratio);
  }
  out += fmt::format("  C factor {:.4f} (paper's printed formula {:.4f})\n\n", model.c_factor(),
                     model.c_factor_paper_formula());
  return out;
}

TwoBodyModel build_model(const Rocket& rocket, const std::string& source) {
  try {
    return TwoBodyModel(rocket);
  } catch (const ModelError& e) {
    throw InputError(source, 0, 0, e.what());
  }
}

int run(const FitCommand& cmd, std::ostream& out) {
  // 1. The invocation (status 2).
  const Method method = parse_method(cmd.method);
  FitOptions options;
  GraphicalOptions goptions;
  for (const std::string& f : cmd.fix) {
    std::pair<int, double> fx;
    try {
      fx = parse_fix(f);
    } catch (const std::invalid_argument& e) {
      usage_error(e.what());
    }
    auto& slot = options.fixed[static_cast<std::size_t>(fx.first)];
    if (slot) usage_error(fmt::format("--fix: {} is given twice", param_names()[static_cast<std::size_t>(fx.first)]));
    slot = fx.second;
  }
  goptions.fixed = options.fixed;
  if (!cmd.loss.empty()) {
    try {
      options.loss = parse_loss(cmd.loss);
    } catch (const std::invalid_argument& e) {
      usage_error(e.what());
    }
  }
  check_positive(cmd.t_max_ms, "--t-max-ms", "ms");
  check_positive(cmd.pitch_noise_mrad, "--pitch-noise-mrad", "mrad");
  check_positive(cmd.yaw_noise_mrad, "--yaw-noise-mrad", "mrad");
  options.pitch_noise_mrad = cmd.pitch_noise_mrad;
  options.yaw_noise_mrad = cmd.yaw_noise_mrad;
  if (!cmd.plot_path.empty() && !plot_format_supported(cmd.plot_path)) {
    usage_error(fmt::format("--plot: {}: unsupported format (use a .png or .svg file name)", cmd.plot_path));
  }
  if (method == Method::kGraphical && options.loss.kind != LossKind::kSquared) {
    usage_error("--loss applies to the least-squares method only (not to --method graphical)");
  }
  if (cmd.data_path.empty()) {
    if (cmd.print_rocket && !cmd.rocket.empty()) {
      const Rocket rocket = resolve_rocket(cmd.rocket);
      out << rocket_block(build_model(rocket, cmd.rocket));
      return kExitOk;
    }
    usage_error("no data file given (usage: lever-fit data.csv [options]; see --help)");
  }

  // 2. The input files (status 3).
  ReadOptions ropt;
  ropt.drop_before_eog = cmd.drop_before_eog;
  ropt.max_samples_per_channel = cmd.max_samples;
  const LeverRecord record = read_lever_csv(cmd.data_path, ropt);
  std::string rocket_source;
  const Rocket rocket = rocket_for_record(cmd.rocket, record.rocket_ref, cmd.data_path, &rocket_source);
  const TwoBodyModel model = build_model(rocket, rocket_source);
  const FitSamples samples = select_samples(record, cmd.t_max_ms);
  int n_free = 0;
  for (const auto& f : options.fixed) n_free += f ? 0 : 1;
  if (static_cast<int>(samples.size()) < n_free) {
    // A bad input file rather than a failed fit: name what the data cannot determine.
    std::string detail;
    try {
      (void)fit(model, samples, options);
    } catch (const FitError& e) {
      detail = e.what();
    }
    if (detail.empty()) detail = fmt::format("not identifiable: {} samples for {} free parameters", samples.size(), n_free);
    if (cmd.t_max_ms) detail += fmt::format(" (samples within --t-max-ms {})", *cmd.t_max_ms);
    throw InputError(cmd.data_path, 0, 0, detail);
  }

  // 3. The fit (status 4).
  std::optional<FitResult> lsq;
  std::optional<GraphicalResult> gr;
  try {
    if (method != Method::kGraphical) lsq = fit(model, samples, options);
    if (method != Method::kLeastSquares) gr = graphical(model, samples, goptions);
  } catch (const FitError& e) {
    throw CommandError{kExitFit, fmt::format("{}: fit failed: {}", cmd.data_path, e.what())};
  }

  ReportContext ctx;
  ctx.input_path = cmd.data_path;
  ctx.flight = record.flight;
  ctx.rocket_source = rocket_source;
  ctx.t_eog_ms = record.t_eog_ms;
  ctx.t_max_ms = cmd.t_max_ms;
  ctx.dropped_before_eog = record.dropped_before_eog;
  ctx.unknown_metadata = record.unknown_keys;
  ctx.method = method;
  ctx.loss = options.loss;
  ctx.fixed = options.fixed;
  ctx.pitch_noise_mrad = cmd.pitch_noise_mrad;
  ctx.yaw_noise_mrad = cmd.yaw_noise_mrad;
  const Report report = make_report(ctx, model, samples, std::move(lsq), std::move(gr));

  std::string text;
  if (cmd.json) {
    nlohmann::ordered_json j = to_json(report);
    if (cmd.print_rocket) j["rocket"]["description"] = describe(rocket);
    text = j.dump(2) + "\n";
  } else {
    if (cmd.print_rocket) text = rocket_block(model);
    text += format_table(report);
  }

  // 4. Output files, then stdout.
  if (!cmd.residuals_path.empty()) write_text_file(cmd.residuals_path, residuals_csv(report), "--residuals");
  if (!cmd.plot_path.empty()) {
    try {
      write_plot(cmd.plot_path, report);
    } catch (const std::exception& e) {
      usage_error(fmt::format("--plot: {}", e.what()));
    }
  }
  out << text;
  out.flush();
  return kExitOk;
}

int not_yet_available(int, char** argv, std::ostream&, std::ostream& err) {
  print_error(err, fmt::format("subcommand '{}' is not yet available", argv[0]));
  return kExitUsage;
}

// The subcommand hook: fill in `run` when a subcommand is implemented.
constexpr std::array<Subcommand, 3> kSubcommands = {{
    {"diagnose", "find where model and data disagree and name the missing effect", run_diagnose_command},
    {"batch", "fit many records and tabulate the results", run_batch_command},
    {"merge", "join the outputs of batch shards (lever-fit merge OUTDIR... -o OUT)", run_merge_command},
}};

}  // namespace

int run_fit(const FitCommand& command, std::ostream& out, std::ostream& err) {
  try {
    return run(command, out);
  } catch (const CommandError& e) {
    print_error(err, e.message);
    return e.status;
  } catch (const InputError& e) {
    print_error(err, e.what());
    return kExitInput;
  } catch (const FitError& e) {
    print_error(err, fmt::format("{}: fit failed: {}", command.data_path, e.what()));
    return kExitFit;
  } catch (const ModelError& e) {
    print_error(err, e.what());
    return kExitUsage;
  } catch (const std::exception& e) {
    print_error(err, fmt::format("{}: internal error: {}", command.data_path, e.what()));
    return kExitFit;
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
  } catch (const std::exception& e) {
    print_error(err, fmt::format("{}: {}", sub.name, e.what()));
    return kExitFit;
  }
}

std::string fit_help_footer() {
  std::string s = "Subcommands (lever-fit WORD ...):\n";
  for (const Subcommand& sub : kSubcommands) {
    s += fmt::format("  {:<10} {}{}\n", sub.name, sub.summary, sub.run ? "" : " (not yet available)");
  }
  s += "\nExit status: 0 fitted; 2 bad invocation; 3 bad input file (CSV, rocket, or fewer samples than free\n"
       "parameters); 4 fit failed or parameters not identifiable. Errors are one line on stderr, and nothing\n"
       "is printed on stdout unless the fit succeeds.\n";
  return s;
}

}  // namespace lever
