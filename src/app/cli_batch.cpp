// `lever-fit batch` and `lever-fit merge`: argument parsing (CLI11) for batch.hpp.
#include "lever/app/cli_batch.hpp"

#include <exception>
#include <filesystem>
#include <functional>
#include <optional>
#include <ostream>
#include <stdexcept>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "lever/batch/archive_page.hpp"
#include "lever/batch/batch.hpp"
#include "lever/app/cli_args.hpp"
#include "lever/app/cli_fit.hpp"
#include "lever/app/exit_status.hpp"
#include "lever/error_status.hpp"
#include "lever/errors.hpp"
#include "lever/estimation/mallaunch.hpp"

namespace lever {

namespace {

constexpr const char* kExitText =
    "Exit status: 0 every flight fitted; 5 the run completed and at least one flight failed (each is\n"
    "recorded in results.jsonl and summary.csv with its one-line error); 2 bad invocation or the output\n"
    "folder cannot be written; 3 bad manifest; 1 an output write failed midway (e.g. disk full) or an\n"
    "internal error; 128+N stopped by signal N (130 SIGINT, 143 SIGTERM): the outputs hold the flights\n"
    "done so far, finish with --resume. Details: docs/batch.md.";

/// The archive page of a finished run (--html), after results.jsonl is complete: its failure
/// is the run's (status 2, naming the flag), a stopped run writes none.
void archive_page(const std::filesystem::path& outdir, const ArchivePageOptions& page, const BatchStats& stats) {
  if (page.page.empty() || stats.stopped) return;
  try {
    write_archive_page(outdir, page);
  } catch (const InputError&) {
    throw;  // a malformed results.jsonl: status 3, as merge reports it
  } catch (const std::runtime_error& e) {
    throw UsageError(fmt::format("--html: {}", e.what()));
  }
}

/// The body's exit status, or the one error map's (app/exit_status.hpp) when it throws.
int guarded(std::ostream& err, const std::function<int()>& body) {
  try {
    return body();
  } catch (...) {
    return report_current_exception(err);
  }
}

}  // namespace

int run_batch_command(int argc, char** argv, std::ostream& out, std::ostream& err) {
  CLI::App app{
      "lever-fit batch: fit every flight of an archive in parallel (and diagnose it with --diagnose), with\n"
      "results sorted by path in OUTDIR/results.jsonl (one JSON object per flight; a good flight's \"report\" is\n"
      "its `lever-fit FILE --json` object) and OUTDIR/summary.csv (one row per flight).",
      "lever-fit batch"};
  app.footer(kExitText);
  app.get_formatter()->column_width(30);
  BatchOptions o;
  ArchivePageOptions page;
  std::string outdir, shard, plot, html, progress = "auto";
  app.add_option("INPUT", o.inputs,
                 "folders (searched recursively for *.csv), manifest CSVs (header path,rocket[,flight]; paths relative "
                 "to the manifest) or single flight files")
      ->required();
  app.add_option("-o,--output", outdir, "output folder (created): results.jsonl, summary.csv")->required();
  app.add_option("-j,--jobs", o.jobs, "worker threads (default: all cores)")->check(CLI::NonNegativeNumber);
  app.add_flag("--diagnose", o.diagnose, "also run the model-discrepancy workflow on each fitted flight (effects found)");
  add_goal_flags(app, o.goal);
  app.add_flag("--resume", o.resume,
               "keep the results already in OUTDIR whose input content and settings are unchanged (failed ones too, "
               "unless --retry-failed); fit the rest");
  app.add_flag("--retry-failed", o.retry_failed, "with --resume: fit again the flights whose result is an error");
  app.add_option("--shard", shard,
                 "I/N: take the I-th of N stable shares of the flights (by a hash of the relative path), 1 <= I <= N");
  app.add_option("--rocket", o.rocket,
                 "rocket for every flight: preset (gem7, gem8) or rocket v1 TOML file; default: the manifest's rocket "
                 "column, else each CSV's '# rocket:' line");
  app.add_option("--summary-plot", plot,
                 fmt::format("draw the distribution of mallaunch rates against the {:g} mrad/s goal to FILE.png or "
                             "FILE.svg",
                             kMallaunchGoal_mrad_s));
  app.add_option("--html", html,
                 "write the archive page to FILE: counts, the rate histogram, every flight in a sortable table "
                 "(failures with their error); docs/html.md");
  app.add_flag("--html-per-flight", page.per_flight,
               "with --html: also one fit page per good flight in FILE's folder, <FILE stem>-flights/, linked");
  app.add_option("--progress", progress, "auto (a bar on a terminal, else plain lines), bar, lines or none")
      ->check(CLI::IsMember({"auto", "bar", "lines", "none"}));
  app.add_option("--progress-interval", o.progress_interval_s, "seconds between plain progress lines (default 10)")
      ->check(CLI::PositiveNumber);
  if (const auto status = parse_arguments(app, argc, argv, out, err, app.get_name())) return *status;
  return guarded(err, [&] {
    check_goal_flags(o.goal);
    o.outdir = outdir;
    o.summary_plot = plot;
    if (!shard.empty()) o.shard = parse_shard(shard);
    o.progress = progress == "bar"    ? ProgressMode::kBar
                 : progress == "lines" ? ProgressMode::kLines
                 : progress == "none"  ? ProgressMode::kNone
                                       : ProgressMode::kAuto;
    if (page.per_flight && html.empty()) throw UsageError("--html-per-flight needs --html FILE");
    page.page = html;
    page.rocket = o.rocket;
    const BatchStats stats = run_batch(o, err);
    archive_page(o.outdir, page, stats);
    return stats.exit_status();
  });
}

int run_merge_command(int argc, char** argv, std::ostream& out, std::ostream& err) {
  CLI::App app{
      "lever-fit merge: join the outputs of batch runs (shards) into one results.jsonl and summary.csv,\n"
      "sorted by path: the same files one unsharded run writes.",
      "lever-fit merge"};
  app.footer(
      "Exit status: 0 every merged flight ok; 5 at least one merged flight failed, or (--allow-partial) flights\n"
      "are missing (each listed on standard error); 3 refused: an OUTDIR that is not a finished shard (no\n"
      "shard.json, or no done.json: stopped, killed or still running), a shard index missing or given twice,\n"
      "shards of another count, archive or options, one flight in two OUTDIRs; 2 bad invocation. Details:\n"
      "docs/batch.md.");
  MergeOptions o;
  std::vector<std::string> dirs;
  std::string outdir, plot;
  app.add_option("OUTDIR", dirs, "output folders of `lever-fit batch` runs (the shards 1..N of one archive)")->required();
  app.add_option("-o,--output", outdir, "output folder (created)")->required();
  app.add_flag("--allow-partial", o.allow_partial,
               "merge unfinished or missing shards too; every missing flight is listed on standard error (exit 5)");
  app.add_option("--summary-plot", plot, "histogram of mallaunch rates to FILE.png or FILE.svg");
  ArchivePageOptions page;
  app.add_option("--html", page.page, "the archive page of the merged results to FILE (as batch --html)");
  if (const auto status = parse_arguments(app, argc, argv, out, err, app.get_name())) return *status;
  return guarded(err, [&] {
    o.dirs.assign(dirs.begin(), dirs.end());
    o.outdir = outdir;
    o.summary_plot = plot;
    const BatchStats stats = run_merge(o, err);
    archive_page(o.outdir, page, stats);
    return stats.exit_status();
  });
}

}  // namespace lever
