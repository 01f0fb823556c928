// `lever-fit pool DIR|FILE... --share F[,F...] -o OUT`: argument parsing and the files
// (docs/pool.md). The archive is walked as batch walks it (collect_flights).
#include "lever/app/cli_pool.hpp"

#include <algorithm>
#include <exception>
#include <filesystem>
#include <ostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "lever/app/cli_args.hpp"
#include "lever/batch/failure_report.hpp"
#include "lever/app/cli_fit.hpp"
#include "lever/app/exit_status.hpp"
#include "lever/error_status.hpp"
#include "lever/errors.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/io/rocket_writer.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/rocket_factors.hpp"
#include "lever/pool/pool.hpp"
#include "lever/pool/pool_report.hpp"

namespace lever {

namespace {

std::vector<int> parse_share(const std::string& text) {
  std::vector<int> out;
  std::stringstream in(text);
  for (std::string name; std::getline(in, name, ',');) {
    const int i = rocket_factor_index(name);
    if (i < 0) {
      throw UsageError(fmt::format("--share: '{}' is not a rocket factor (factors: {})", name,
                                   fmt::join(rocket_factor_names(), ", ")));
    }
    for (const int j : out)
      if (j == i) throw UsageError(fmt::format("--share: '{}' is given twice", name));
    out.push_back(i);
  }
  if (out.empty()) throw UsageError("--share: no factor given");
  return out;
}

std::string per_flight_names() {
  std::string names;
  for (const Effect e : per_flight_effects()) names += (names.empty() ? "" : ", ") + effect_info(e).name;
  return names;
}

std::vector<Effect> parse_per_flight_flag(const std::string& text) {
  std::vector<std::string> names;
  std::stringstream in(text);
  for (std::string name; std::getline(in, name, ',');) names.push_back(name);
  if (names.empty()) throw UsageError("--per-flight: no effect given");
  try {
    return parse_per_flight(names);
  } catch (const std::invalid_argument& e) {
    throw UsageError(fmt::format("--per-flight: {}", e.what()));
  }
}

struct Files {
  std::string outdir, write_rocket, plot;
};

int run(const std::vector<std::string>& inputs, const std::string& share, const std::string& per_flight,
        const std::string& rocket_flag, const Files& files, const PoolOptions& given, std::ostream& out,
        std::ostream& err) {
  PoolOptions options = given;
  options.share = parse_share(share);
  if (!per_flight.empty()) options.per_flight = parse_per_flight_flag(per_flight);
  if (!files.plot.empty()) check_plot_flag(files.plot);  // before the archive is fitted
  const std::string& outdir = files.outdir;
  const std::string& write_rocket = files.write_rocket;
  const PoolResult result = pool_archive(inputs, rocket_flag, options);
  std::error_code ec;
  std::filesystem::create_directories(outdir, ec);
  if (ec) throw UsageError(fmt::format("-o: cannot create {}: {}", outdir, ec.message()));
  write_flag_file((std::filesystem::path(outdir) / "pool.json").string(), [&] { return pool_json(result).dump(2) + "\n"; },
                  "-o");
  write_flag_file((std::filesystem::path(outdir) / "flights.csv").string(), [&] { return pool_csv(result); }, "-o");
  if (!write_rocket.empty()) {
    const std::string note = fmt::format(
        "written by lever-fit pool from {} flights: the shared factors applied to {}, their sigmas as tolerances",
        result.flights.size(), result.rocket_source);
    write_flag_file(write_rocket, [&] { return rocket_toml(result.pooled_rocket(), note); }, "--write-rocket");
  }
  if (!files.plot.empty()) {
    try {
      write_pool_plot(files.plot, result);
    } catch (const std::exception& e) {  // the figure (PLplot) or the file
      throw UsageError(fmt::format("--plot: {}", e.what()));
    }
  }
  out << format_pool(result);
  // Each distinct error once, with its count (a folder of copied records fails alike).
  std::vector<FlightFailure> failures;
  for (const auto& [path, error] : result.failed) failures.push_back({failures.size(), path, error});
  const std::string listed = (std::filesystem::path(files.outdir) / "flights.csv").string();
  for (const std::string& line : failure_report_lines(failures, 20, listed)) print_error(err, line);
  if (!result.failed.empty()) {
    err << fmt::format("lever-fit pool: {} of {} flights failed and were left out\n", result.failed.size(),
                       result.failed.size() + result.flights.size());
    return 5;
  }
  return 0;
}

}  // namespace

int run_pool_command(int argc, char** argv, std::ostream& out, std::ostream& err) {
  CLI::App app{
      "lever-fit pool: one least-squares problem over an archive of one rocket type for the rocket factors its\n"
      "flights share (e.g. the joint stiffness): each flight's six EOG parameters (and its own --per-flight effects)\n"
      "plus the shared factors, solved by Ceres' Schur-complement solver; a homogeneity test names the flights\n"
      "that disagree (docs/pool.md).",
      "lever-fit pool"};
  app.footer(
      "Outputs: OUTDIR/pool.json (shared factors with sigma and correlation, homogeneity), OUTDIR/flights.csv,\n"
      "with --plot the figure of the flights' own estimates.\n"
      "Exit status: 0 done; 5 done, some flights unreadable or not fitted (left out); 2 bad invocation (unknown\n"
      "--share factor or --per-flight effect, an output (-o, --plot, --write-rocket) that cannot be written, two\n"
      "rockets without --rocket); 3 bad rocket file; 4 fewer flights than shared factors or the solve failed.");
  app.get_formatter()->column_width(30);
  std::vector<std::string> inputs;
  std::string share, per_flight, rocket, loss;
  Files files;
  PoolOptions options;
  double t_max = 0.0;
  bool no_priors = false;
  app.add_option("INPUT", inputs, "folders (searched for *.csv), manifest CSVs or flight files, as for batch")->required();
  app.add_option("--share", share,
                 fmt::format("comma-separated rocket factors common to all flights ({})", fmt::join(rocket_factor_names(), ", ")))
      ->required();
  app.add_option("--per-flight", per_flight,
                 fmt::format("comma-separated catalog effects each flight has its own parameters of, besides its six "
                             "({}; flights.csv gets their values)",
                             per_flight_names()));
  app.add_option("-o,--output", files.outdir, "output folder (created): pool.json, flights.csv")->required();
  app.add_option("--rocket", rocket, "rocket of every flight: preset or rocket v1 TOML; default: the flights' own");
  app.add_option("--write-rocket", files.write_rocket,
                 "write the rocket with the pooled factors (sigmas as tolerances) to FILE");
  app.add_option("--plot", files.plot,
                 "figure of each flight's own estimate of each shared factor against the pooled value: FILE.png or "
                 "FILE.svg");
  const CLI::Option* o_tmax = app.add_option("--t-max-ms", t_max, "fit window of every flight [ms after EOG]");
  app.add_option("--loss", loss,
                 "robust loss per sample, in every flight's first fit and in the pooled problem: huber:S or cauchy:S "
                 "(S in mrad); default none");
  app.add_flag("--no-priors", no_priors, "ignore the rocket file's tolerances of the shared factors as priors");
  std::string large_motion = "auto";
  app.add_option("--large-motion", large_motion,
                 "correct every flight for the closed form's own error at large motion: auto (when a few flights' "
                 "defects say it would move a shared factor by more than 0.2 sigma), on, off (default auto)");
  app.add_option("--flag-level", options.flag_level, "family-wise level of naming a disagreeing flight (default 0.01)")
      ->check(CLI::Range(1e-12, 0.5));
  if (const auto status = parse_arguments(app, argc, argv, out, err, "lever-fit pool")) return *status;
  try {
    if (o_tmax->count() > 0) {
      if (!(t_max > 0.0)) throw UsageError(fmt::format("--t-max-ms: must be positive (got {})", t_max));
      options.t_max_ms = t_max;
    }
    options.priors = !no_priors;
    try {
      options.large_motion = parse_large_motion_mode(large_motion);
    } catch (const std::invalid_argument& e) {
      throw UsageError(fmt::format("--large-motion: {}", e.what()));
    }
    // The simulations are each flight's own: any number of threads gives the same bytes.
    options.defect_jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    if (!loss.empty()) {
      try {
        options.fit.loss = parse_loss(loss);
      } catch (const std::invalid_argument& e) {
        throw UsageError(fmt::format("--loss: {}", e.what()));
      }
    }
    return run(inputs, share, per_flight, rocket, files, options, out, err);
  } catch (...) {
    return report_current_exception(err);
  }
}

}  // namespace lever
