#pragma once
// Argument texts shared by the subcommands (diagnose, plan): each parser throws UsageError
// whose message starts with the flag, so every command words the same mistake the same way.

#include <cstddef>
#include <functional>
#include <iosfwd>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "lever/estimation/goal.hpp"
#include "lever/model/effects.hpp"

namespace CLI {
class App;
}

namespace lever {

/// CLI11's parse of a command, the one every command uses: nullopt to go on, else the status
/// to return (0 after --help on `out`; kExitUsage after the one-line error "PROGRAM: ... (see
/// COMMAND --help)" on `err`). A misspelt flag gets the nearest known one ("unknown flag
/// '--jsn': did you mean --json?"); with `subcommand_words`, a first argument that is no
/// existing file but nearly one of them gets that word ("unknown subcommand 'diagnos': did
/// you mean diagnose?").
std::optional<int> parse_arguments(CLI::App& app, int argc, char** argv, std::ostream& out, std::ostream& err,
                                   std::string_view command, std::span<const std::string_view> subcommand_words = {},
                                   std::string_view program = "lever-fit");

/// "a,b,c" of catalog effect names (model/effects.hpp); an unknown name lists the known ones.
std::vector<Effect> parse_effect_list(const std::string& text, std::string_view flag);

/// Exactly `count` comma-separated finite numbers.
std::vector<double> parse_number_list(const std::string& text, std::size_t count, std::string_view flag);

/// The figure name of a --plot flag: a .png or .svg file, any case (report/plot_session.hpp).
void check_plot_flag(const std::string& path, std::string_view flag = "--plot");

/// Writes the file `make` builds to `path` atomically (io/atomic_file); a failure to build or
/// to write is a UsageError naming the flag that asked for the file ("--html: PATH: cannot
/// write ..."): every file output of every command exits 2 when it cannot be written.
void write_flag_file(const std::string& path, const std::function<std::string()>& make, std::string_view flag = "--html");

/// --goal-mrad-s and --confidence, the same on every command that decides the goal
/// (docs/goal.md). The goal is empty when not given (the rocket file's, else 10 mrad/s).
using GoalFlags = GoalRequest;

/// Adds both flags to `app`; `flags` is filled by the parse.
void add_goal_flags(CLI::App& app, GoalFlags& flags);

/// UsageError "--goal-mrad-s: ..." or "--confidence: ..." for a value goal_spec_problem refuses.
void check_goal_flags(const GoalFlags& flags);

/// The catalog's effect names, comma-separated (for --help and messages).
std::string effect_names();

}  // namespace lever
