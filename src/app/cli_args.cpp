// Argument texts shared by the subcommands (cli_args.hpp).
#include "lever/app/cli_args.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include "lever/app/cli_fit.hpp"
#include "lever/error_status.hpp"
#include "lever/io/atomic_file.hpp"
#include "lever/nearest_word.hpp"
#include "lever/quote.hpp"
#include "lever/report/plot_session.hpp"

namespace lever {

namespace {

/// The flag names of `app` ("--json", "-o"), for "did you mean".
std::vector<std::string> flag_names(const CLI::App& app) {
  std::vector<std::string> names;
  for (const CLI::Option* o : app.get_options()) {
    for (const std::string& l : o->get_lnames()) names.push_back("--" + l);
    for (const std::string& s : o->get_snames()) names.push_back("-" + s);
  }
  return names;
}

std::string without_dashes(std::string_view flag) {
  while (flag.starts_with('-')) flag.remove_prefix(1);
  return std::string(flag);
}

/// The known flag `flag` (as typed, "--jsn" or "--jsn=1") was probably meant to be: nearest by
/// edit distance of the names without their dashes, or the same name with other dashes.
std::optional<std::string> nearest_flag(std::string_view flag, const std::vector<std::string>& known) {
  const std::string typed = without_dashes(flag.substr(0, flag.find('=')));
  std::vector<std::string> bare;
  for (const std::string& k : known) {
    bare.push_back(without_dashes(k));
    if (bare.back() == typed) return k;  // "-json" for "--json"
  }
  const std::optional<std::string> near = nearest_word(typed, bare);
  if (!near) return std::nullopt;
  return known[static_cast<std::size_t>(std::find(bare.begin(), bare.end(), *near) - bare.begin())];
}

/// CLI11's "The following argument was not expected: X", with the flag each misspelt one was
/// probably meant to be: "unknown flag '--jsn': did you mean --json?".
std::string extras_message(const CLI::App& app, const CLI::ExtrasError& e) {
  const std::vector<std::string> extras = app.remaining();
  const std::vector<std::string> known = flag_names(app);
  std::vector<std::string> parts;
  bool suggested = false;
  bool after_unknown_flag = false;
  for (const std::string& x : extras) {
    if (!x.starts_with('-')) {
      // Right after an unknown flag, most likely its value: not worth a word of its own.
      if (!after_unknown_flag) parts.push_back(fmt::format("argument {} not expected", quote_input(x)));
      after_unknown_flag = false;
      continue;
    }
    after_unknown_flag = x.find('=') == std::string::npos;
    const std::optional<std::string> near = nearest_flag(x, known);
    suggested = suggested || near.has_value();
    parts.push_back(near ? fmt::format("unknown flag {}: did you mean {}?", quote_input(x), *near)
                         : fmt::format("unknown flag {}", quote_input(x)));
  }
  if (!suggested || parts.empty()) return e.what();
  return fmt::format("{}", fmt::join(parts, "; "));
}

}  // namespace

std::optional<int> parse_arguments(CLI::App& app, int argc, char** argv, std::ostream& out, std::ostream& err,
                                   std::string_view command, std::span<const std::string_view> subcommand_words,
                                   std::string_view program) {
  const auto usage_error = [&](const std::string& message) {
    print_error(err, fmt::format("{} (see {} --help)", message, command), program);
    return kExitUsage;
  };
  if (argc > 1 && !subcommand_words.empty()) {
    // A first word that is no file but nearly a subcommand is a misspelt subcommand, not a data
    // file (nor "argument not expected" for the file after it).
    const std::string_view word = argv[1];
    std::error_code ec;
    if (!word.starts_with('-') && !std::filesystem::exists(std::filesystem::path(word), ec)) {
      const std::vector<std::string> words(subcommand_words.begin(), subcommand_words.end());
      if (const std::optional<std::string> near = nearest_word(word, words))
        return usage_error(fmt::format("unknown subcommand {}: did you mean {}?", quote_input(word), *near));
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    out << app.help();
    return kExitOk;
  } catch (const CLI::ExtrasError& e) {
    return usage_error(extras_message(app, e));
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) {
      out << app.help();
      return kExitOk;
    }
    return usage_error(e.what());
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

void write_flag_file(const std::string& path, const std::function<std::string()>& make, std::string_view flag) {
  try {
    write_file_atomically(path, make());
  } catch (const std::runtime_error& e) {  // the figure (PLplot) or the file
    throw UsageError(fmt::format("{}: {}", flag, e.what()));
  } catch (const std::invalid_argument& e) {
    throw UsageError(fmt::format("{}: {}", flag, e.what()));
  }
}

}  // namespace lever
