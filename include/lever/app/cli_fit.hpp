#pragma once
// Library side of the `lever-fit` command: the parsed arguments, the run function and the
// subcommand table. tools/lever-fit.cpp only parses argv (CLI11) into FitCommand and
// dispatches, so other front ends (tests, batch runs) can call run_fit directly.
//
// Exit statuses (errors.hpp): 0 fitted; 2 bad invocation; 3 bad input file (CSV, rocket, or
// fewer samples than free parameters); 4 fit failed or not identifiable. Every error is one
// line on `err`, "lever-fit: <file>:<line>:<col>: <problem>", and nothing is written to `out`
// unless the run succeeds (the report is built in memory and printed at the end).

#include <cstddef>
#include <iosfwd>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "lever/app/cli_args.hpp"

namespace lever {

/// Arguments of `lever-fit data.csv [...]`, as given (validated by run_fit).
struct FitCommand {
  std::string data_path;                 ///< lever-csv v1 file (may be empty with --print-rocket)
  std::string rocket;                    ///< --rocket NAME|FILE (empty: the CSV's `# rocket:`)
  std::string method = "least-squares";  ///< --method least-squares|graphical|both
  std::vector<std::string> fix;          ///< --fix NAME=VALUE (display units), repeatable
  std::string loss;                      ///< --loss huber:S|cauchy:S|none (S in mrad)
  std::optional<double> t_max_ms;        ///< --t-max-ms: use samples with t - t_eog <= T
  std::optional<double> validate_after_ms;  ///< --validate-after-ms: fit before T, predict the rest
  std::optional<double> pitch_noise_mrad;  ///< --pitch-noise-mrad
  std::optional<double> yaw_noise_mrad;    ///< --yaw-noise-mrad
  bool drop_before_eog = false;          ///< --drop-before-eog
  std::size_t max_samples = 200000;      ///< --max-samples: per channel (kDefaultMaxSamplesPerChannel)
  bool json = false;                     ///< --json
  std::string residuals_path;            ///< --residuals FILE.csv
  std::string plot_path;                 ///< --plot FILE.svg|FILE.png
  std::string html_path;                 ///< --html FILE (report/html.hpp)
  bool print_rocket = false;             ///< --print-rocket
  GoalFlags goal;                        ///< --goal-mrad-s, --confidence
};

/// Run the fit command; returns the exit status.
int run_fit(const FitCommand& command, std::ostream& out, std::ostream& err);

/// Program name used in messages.
inline constexpr std::string_view kProgramName = "lever-fit";

/// Print "lever-fit: <message>" (or "<program>: <message>") as exactly one line (newlines in
/// message become "; ").
void print_error(std::ostream& err, std::string_view message, std::string_view program = kProgramName);

// ---------------------------------------------------------------------------------------
// Subcommands: `lever-fit WORD args...` with WORD one of the table's names runs its entry.
// To add one, implement `int run_WORD(int argc, char** argv, std::ostream&, std::ostream&)`
// (argv[0] is the word itself) and put it into the table in src/cli_fit.cpp. Entries whose
// `run` is null print "not yet available" and exit with status 2.

using SubcommandMain = int (*)(int argc, char** argv, std::ostream& out, std::ostream& err);

struct Subcommand {
  std::string_view name;
  std::string_view summary;
  SubcommandMain run = nullptr;  ///< null: not yet available
};

/// The subcommand table ("diagnose", "batch", "merge").
std::span<const Subcommand> subcommands();

/// The entry for `word`, or null when `word` is not a subcommand (then it is a data file).
const Subcommand* find_subcommand(std::string_view word);

/// Run a subcommand with argv starting at its word; returns the exit status.
int run_subcommand(const Subcommand& sub, int argc, char** argv, std::ostream& out, std::ostream& err);

/// Text for --help: the subcommands and exit statuses (appended by the tool).
std::string fit_help_footer();

}  // namespace lever
