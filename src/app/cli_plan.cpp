// `lever-fit plan` (cli_plan.hpp): argument handling only. The plan is make_plan
// (estimation/plan), its views report/plan_report; method in docs/plan.md.
#include "lever/app/cli_plan.hpp"

#include <algorithm>
#include <cmath>
#include <ostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "lever/app/cli_args.hpp"
#include "lever/app/cli_fit.hpp"
#include "lever/app/exit_status.hpp"
#include "lever/errors.hpp"
#include "lever/quote.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/report/html.hpp"
#include "lever/io/rocket_file.hpp"

namespace lever {

namespace {

PlanSweep parse_sweep(const std::string& text) {
  const auto eq = text.find('=');
  if (eq == std::string::npos)
    throw UsageError(fmt::format("--sweep: {} is not NAME=LO:HI[:POINTS] (NAME rate or t_end)", quote_input(text)));
  const std::string name = text.substr(0, eq);
  PlanSweep s;
  if (name == "rate") s.quantity = PlanSweep::Quantity::kRate;
  else if (name == "t_end") s.quantity = PlanSweep::Quantity::kTEnd;
  else throw UsageError(fmt::format("--sweep: unknown quantity {} (use rate or t_end)", quote_input(name)));
  std::string range = text.substr(eq + 1);
  std::replace(range.begin(), range.end(), ':', ',');
  const auto parts = std::count(range.begin(), range.end(), ',') + 1;
  if (parts != 2 && parts != 3)
    throw UsageError(fmt::format("--sweep: {} is not NAME=LO:HI[:POINTS]", quote_input(text)));
  const std::vector<double> v = parse_number_list(range, static_cast<std::size_t>(parts), "--sweep");
  s.lo = v[0];
  s.hi = v[1];
  if (parts == 3) {
    if (v[2] != std::floor(v[2])) throw UsageError("--sweep: the number of points must be an integer");
    s.points = static_cast<int>(std::clamp(v[2], -1.0, 1e6));
  }
  return s;
}

}  // namespace

// Over 80 lines for a reason: most of it is the table of 15 CLI11 flag declarations, one line
// (or two) each, read top to bottom as the command's --help; the work is make_plan's.
int run_plan_command(int argc, char** argv, std::ostream& out, std::ostream& err) {
  CLI::App app{"lever-fit plan: predicted 1-sigma of the six parameters and of the mallaunch rate |omega'|\n"
               "(Cramer-Rao), their correlations and the detection limit of every catalog effect for a proposed\n"
               "optical-lever sampling, before the flight (docs/plan.md).",
               "lever-fit plan"};
  std::string rocket_flag = "gem8", times_path, eog_text, alpha_text, plot_path, html_path;
  std::string effect_name = "joint_stiffness";
  std::vector<std::string> sweep_texts;
  double rate = 0, t_end = 0, noise = 0.1, target = 0, significance = 0.01;
  bool pitch_only = false, yaw_only = false, json = false;
  app.add_option("--rocket", rocket_flag, "rocket preset (gem7, gem8) or rocket TOML file")->capture_default_str();
  auto* o_rate = app.add_option("--rate-hz", rate, "uniform sampling at this frame rate [Hz] (default 1000)");
  auto* o_times = app.add_option("--times-ms", times_path,
                                 "use the sample instants of a lever-csv file (per channel; its angles are ignored)");
  o_rate->excludes(o_times);
  auto* o_tend = app.add_option("--t-end-ms", t_end, "last instant after EOG [ms] (default 250; with --times-ms a cut)");
  app.add_option("--noise-mrad", noise, "noise 1-sigma per sample [mrad]")->capture_default_str();
  app.add_flag("--pitch-only", pitch_only, "only the pitch channel is recorded");
  app.add_flag("--yaw-only", yaw_only, "only the yaw channel is recorded");
  auto* o_eog = app.add_option("--eog", eog_text,
                               "assumed EOG state theta_n0,psi_n0 [mrad],theta_rate_n0,psi_rate_n0 [mrad/s] "
                               "(default: the seed paper's GEM 8 estimates)");
  auto* o_alpha = app.add_option("--alpha-mrad", alpha_text, "assumed thrust misalignment y,z [mrad]");
  app.add_flag("--json", json, "print the plan as JSON (schema lever-fit-plan/1)");
  app.add_option("--plot", plot_path, "figure of the sweep curves with the target line: FILE.png or FILE.svg");
  app.add_option("--html", html_path,
                 "write the plan as one self-contained HTML page to FILE (sigmas, limits, the sweep and its figure)");
  app.add_option("--sweep", sweep_texts, "rate=LO:HI[:N] or t_end=LO:HI[:N], log-spaced (default 12 points); repeatable")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  app.add_option("--sweep-effect", effect_name, "the detection limit tabulated in the sweep")->capture_default_str();
  auto* o_target = app.add_option("--target-sigma-mrad-s", target,
                                  "goal for sigma(|omega'|) [mrad/s]: the cheapest swept setting reaching it");
  app.add_option("--significance", significance, "diagnose's significance level (as its --significance)")
      ->capture_default_str();
  GoalFlags goal;
  add_goal_flags(app, goal);
  if (const auto status = parse_arguments(app, argc, argv, out, err, "lever-fit plan")) return *status;

  try {
    check_goal_flags(goal);
    PlanRequest r;
    r.goal = goal;
    r.rocket = resolve_rocket(rocket_flag);
    r.rocket_name = rocket_flag;
    if (o_rate->count() > 0) r.rate_hz = rate;
    if (o_tend->count() > 0) r.t_end_ms = t_end;
    if (!times_path.empty()) {
      std::vector<double> tp, ty;
      plan_instants(read_lever_csv(times_path), tp, ty);
      r.pitch_times_ms = tp;
      r.yaw_times_ms = ty;
      r.times_source = times_path;
    }
    if (pitch_only && yaw_only) throw UsageError("--pitch-only and --yaw-only exclude each other");
    r.pitch = !yaw_only;
    r.yaw = !pitch_only;
    r.noise_mrad = noise;
    r.eog_display = plan_default_eog();
    if (o_eog->count() > 0) r.eog_display.head<4>() = Eigen::Vector4d(parse_number_list(eog_text, 4, "--eog").data());
    if (o_alpha->count() > 0)
      r.eog_display.tail<2>() = Eigen::Vector2d(parse_number_list(alpha_text, 2, "--alpha-mrad").data());
    const auto eff = effect_from_name(effect_name);
    if (!eff) throw UsageError(fmt::format("--sweep-effect: unknown effect {} (known: {})", quote_input(effect_name), effect_names()));
    r.sweep_effect = *eff;
    if (!(significance > 0.0 && significance < 1.0))
      throw UsageError(fmt::format("--significance must be between 0 and 1 (got {})", significance));
    r.criterion.significance = significance;
    r.criterion.candidates = selection_candidates();
    for (const std::string& s : sweep_texts) r.sweeps.push_back(parse_sweep(s));
    if (o_target->count() > 0) r.target_sigma_mrad_s = target;
    if (!plot_path.empty()) {
      check_plot_flag(plot_path);
      if (r.sweeps.empty()) throw UsageError("--plot draws the sweep curves: give --sweep");
    }
    const PlanResult plan = make_plan(r);
    const std::string text = json ? plan_json(plan).dump(2) + "\n" : format_plan(plan);
    if (!plot_path.empty()) {
      try {
        write_plan_plot(plot_path, plan);
      } catch (const std::exception& e) {
        throw UsageError(fmt::format("--plot: {}", e.what()));
      }
    }
    if (!html_path.empty()) write_flag_file(html_path, [&] { return plan_html(plan); });
    out << text;
    out.flush();
    return kExitOk;
  } catch (...) {
    return report_current_exception(err, "plan");
  }
}

}  // namespace lever
