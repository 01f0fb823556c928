#pragma once
// Batch refits of archived flights: `lever-fit batch` and `lever-fit merge` (docs/batch.md).
//
// Every flight is read once and fitted by fit_flight (report/flight.hpp), the typed API
// behind `lever-fit FILE --json`, so a good flight's "report" in results.jsonl is that
// command's JSON object (to_json of the same Report). Results stream into an append-only
// journal (OUTDIR/journal.jsonl, complete lines only, fsynced about once a second);
// OUTDIR/results.jsonl and OUTDIR/summary.csv are rebuilt from it, sorted by path, through
// temporary files renamed into place, at the end of a run and after SIGINT/SIGTERM. A killed
// run therefore leaves the previous complete outputs plus the journal, and --resume picks up
// every complete result from both. OUTDIR/shard.json and OUTDIR/done.json say whether the
// folder holds its whole shard (completeness.hpp).
//
// Exit statuses (besides errors.hpp's 2 bad invocation, 3 bad manifest): 0 every flight
// fitted; kExitSomeFailed when at least one flight failed (each recorded with its error);
// 128 + N when stopped by signal N (outputs hold the flights done so far).

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <iosfwd>
#include <string>
#include <string_view>
#include <vector>

#include "lever/batch/work_list.hpp"
#include "lever/estimation/goal.hpp"

namespace lever {

/// Batch exit status: the run completed but at least one flight failed.
inline constexpr int kExitSomeFailed = 5;

/// Schema name of a results.jsonl line.
inline constexpr std::string_view kBatchSchema = "lever-fit-batch/2";

// --- Runs ----------------------------------------------------------------------------------

enum class ProgressMode { kAuto, kBar, kLines, kNone };

struct BatchOptions {
  std::vector<std::string> inputs;
  std::filesystem::path outdir;
  int jobs = 0;               ///< worker threads; 0: all cores
  bool diagnose = false;      ///< also run the discrepancy workflow on each good flight
  GoalRequest goal;           ///< --goal-mrad-s, --confidence (part of the settings hash)
  /// Reuse the results in OUTDIR whose input content hash and settings hash are unchanged:
  /// ok ones, and failed ones too unless retry_failed (a failure of unchanged input with
  /// unchanged settings would fail the same way; an unreadable file has no hash and is retried).
  bool resume = false;
  bool retry_failed = false;
  ShardSpec shard{};
  std::string rocket;         ///< --rocket for every flight (overrides manifest and `# rocket:`)
  std::filesystem::path summary_plot;
  ProgressMode progress = ProgressMode::kAuto;
  double progress_interval_s = 10.0;  ///< plain progress lines (not a terminal)
  bool handle_signals = true;          ///< SIGINT/SIGTERM stop the run cleanly
  const std::atomic<bool>* stop = nullptr;  ///< another way to ask for a clean stop (tests)
  /// Finished lines held back for a slower flight ahead of them in path order, at most; beyond
  /// that (or after a second) they go to the journal out of order and the final files are
  /// rebuilt instead of renamed into place. Bounds the memory of a run (tests set it small).
  std::size_t max_held_lines = 4096;
  /// Called on the worker with the flight's index before the flight is read (tests: a flight
  /// that waits for an event, so that an ordering is forced on a machine of any speed).
  std::function<void(std::size_t)> before_flight;
};

struct BatchStats {
  std::size_t total = 0;      ///< flights in this shard
  std::size_t ok = 0;
  std::size_t failed = 0;
  std::size_t fitted = 0;     ///< flights processed by this run (ok or failed)
  std::size_t reused = 0;     ///< results taken over by --resume (ok or failed)
  std::size_t not_done = 0;   ///< left out after a stop
  std::size_t missing = 0;    ///< merge --allow-partial: flights of the archive without a result
  int signal = 0;             ///< the signal that stopped the run, 0 if none
  bool stopped = false;
  bool in_place = false;      ///< the journal was renamed to results.jsonl (else: rebuilt)
  double seconds = 0.0;

  /// The exit status of the run (0, kExitSomeFailed or 128 + signal).
  int exit_status() const;
};

/// Run a batch. Writes progress and the last summary line to `err`. Throws
/// std::invalid_argument for a bad invocation, InputError for a bad manifest and
/// std::runtime_error when OUTDIR cannot be written.
BatchStats run_batch(const BatchOptions& options, std::ostream& err);

struct MergeOptions {
  std::vector<std::filesystem::path> dirs;  ///< OUTDIRs of `lever-fit batch` runs (shards)
  std::filesystem::path outdir;
  std::filesystem::path summary_plot;
  /// Merge unfinished and missing shards too, listing every missing flight on `err`.
  bool allow_partial = false;
};

/// Join the results of the shards of one archive into OUTDIR (results.jsonl, summary.csv,
/// sorted by path; shard.json 1/1 and, when nothing is missing, done.json). Refuses, with an
/// InputError naming the folder or flight, a folder that is not a batch output, shards of
/// different counts, archives or options, a shard index twice, a flight in two folders, and
/// (unless allow_partial) an unfinished or missing shard (completeness.hpp).
BatchStats run_merge(const MergeOptions& options, std::ostream& err);

// The subcommands `lever-fit batch` and `lever-fit merge` are the app's: lever/app/cli_batch.hpp.

}  // namespace lever
