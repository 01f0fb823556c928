// Argument texts shared by the subcommands (cli_args.hpp).
#include "lever/app/cli_args.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "lever/app/cli_fit.hpp"
#include "lever/error_status.hpp"
#include "lever/io/atomic_file.hpp"
#include "lever/quote.hpp"
#include "lever/report/plot_session.hpp"

namespace lever {

std::optional<int> parse_arguments(CLI::App& app, int argc, char** argv, std::ostream& out, std::ostream& err,
                                   std::string_view command) {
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
    print_error(err, fmt::format("{} (see {} --help)", e.what(), command));
    return kExitUsage;
  }
  return std::nullopt;
}

void add_goal_flags(CLI::App& app, GoalFlags& flags) {
  app.add_option_function<double>("--goal-mrad-s", [&flags](const double& v) { flags.goal_mrad_s = v; },
                 "the mallaunch-rate goal the total rate is decided against [mrad/s]; default the rocket file's "
                 "[goal] mallaunch_rate_mrad_s, else 10 (docs/goal.md)");
  app.add_option("--confidence", flags.confidence,
                 "confidence of the goal decision and of the rate's interval: meets when P(rate > goal) < 1 - c, "
                 "exceeds when P > c (default 0.95)");
}

void check_goal_flags(const GoalFlags& flags) {
  if (flags.goal_mrad_s && !goal_spec_problem({*flags.goal_mrad_s, kGoalConfidence}).empty())
    throw UsageError(fmt::format("--goal-mrad-s: must be a rate above 0 mrad/s (got {})", *flags.goal_mrad_s));
  if (!goal_spec_problem({kMallaunchGoal_mrad_s, flags.confidence}).empty())
    throw UsageError(fmt::format("--confidence: must lie between 0.5 and 1, exclusive (got {})", flags.confidence));
}

std::string effect_names() {
  std::string names;
  for (const EffectInfo& e : effect_catalog()) {
    if (!names.empty()) names += ',';
    names += e.name;
  }
  return names;
}

std::vector<Effect> parse_effect_list(const std::string& text, std::string_view flag) {
  std::vector<Effect> effects;
  std::stringstream ss(text);
  std::string name;
  while (std::getline(ss, name, ',')) {
    const auto e = effect_from_name(name);
    if (!e) throw UsageError(fmt::format("{}: unknown effect {} (known: {})", flag, quote_input(name), effect_names()));
    effects.push_back(*e);
  }
  return effects;
}

std::vector<double> parse_number_list(const std::string& text, std::size_t count, std::string_view flag) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double x = 0.0;
    try {
      x = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || !std::isfinite(x))
      throw UsageError(fmt::format("{}: {} is not a number", flag, quote_input(item)));
    v.push_back(x);
  }
  if (v.size() != count)
    throw UsageError(fmt::format("{}: expected {} comma-separated numbers (got {})", flag, count, quote_input(text)));
  return v;
}

void check_plot_flag(const std::string& path, std::string_view flag) {
  if (!plot_format_supported(path))
    throw UsageError(fmt::format("{}: {}: unsupported format (use a .png or .svg file name)", flag, path));
}

void write_html_flag(const std::string& path, const std::function<std::string()>& make, std::string_view flag) {
  try {
    write_file_atomically(path, make());
  } catch (const std::runtime_error& e) {  // the figure (PLplot) or the file
    throw UsageError(fmt::format("{}: {}", flag, e.what()));
  } catch (const std::invalid_argument& e) {
    throw UsageError(fmt::format("{}: {}", flag, e.what()));
  }
}

}  // namespace lever
