#pragma once
// Batch refits of archived flights: `lever-fit batch` and `lever-fit merge` (docs/batch.md).
//
// Every flight is fitted by run_fit, the very function behind `lever-fit FILE --json`, so a
// good flight's "report" in results.jsonl is that command's JSON object. Results stream into
// an append-only journal (OUTDIR/journal.jsonl, complete lines only, fsynced about once a
// second); OUTDIR/results.jsonl and OUTDIR/summary.csv are rebuilt from it, sorted by path,
// through temporary files renamed into place, at the end of a run and after SIGINT/SIGTERM.
// A killed run therefore leaves the previous complete outputs plus the journal, and --resume
// picks up every complete result from both.
//
// Exit statuses (besides errors.hpp's 2 bad invocation, 3 bad manifest): 0 every flight
// fitted; kExitSomeFailed when at least one flight failed (each recorded with its error);
// 128 + N when stopped by signal N (outputs hold the flights done so far).

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace lever {

/// Batch exit status: the run completed but at least one flight failed.
inline constexpr int kExitSomeFailed = 5;

/// Schema name of a results.jsonl line.
inline constexpr std::string_view kBatchSchema = "lever-fit-batch/1";

// --- Hashing -----------------------------------------------------------------------------

inline constexpr std::uint64_t kFnvOffset = 14695981039346656037ull;
inline constexpr std::uint64_t kFnvPrime = 1099511628211ull;

/// FNV-1a, 64 bits, continuing from `h`.
constexpr std::uint64_t fnv1a64(std::string_view bytes, std::uint64_t h = kFnvOffset) {
  for (const char c : bytes) {
    h ^= static_cast<std::uint8_t>(c);
    h *= kFnvPrime;
  }
  return h;
}

/// "fnv1a64:" and 16 lower-case hex digits.
std::string hash_string(std::uint64_t h);

// --- Work list -----------------------------------------------------------------------------

/// `--shard I/N`: the I-th of N shares, 1 <= I <= N.
struct ShardSpec {
  int index = 1;
  int count = 1;
};

/// Parse "I/N" (1 <= I <= N). Throws std::invalid_argument with a one-line message.
ShardSpec parse_shard(std::string_view text);

/// The share (1..count) a relative path belongs to: splitmix64(FNV-1a 64 of the path's
/// bytes, '/' separated) mod count, plus one. Depends on the path only.
int shard_of(std::string_view relative_path, int count);

/// One flight of the work list.
struct BatchFlight {
  std::string path;    ///< as opened (and as in the report): INPUT folder / relative path
  std::string rel;     ///< relative to its INPUT folder or manifest: the shard key
  std::string rocket;  ///< manifest rocket (preset, or path resolved against the manifest's folder)
  std::string flight;  ///< manifest flight label (empty: none)
};

/// Expand INPUT arguments: a folder is searched recursively for *.csv files (a manifest
/// found inside is a flight file like any other); a file whose first line that is not a
/// comment is a header starting with `path` is a manifest `path,rocket[,flight]` (relative
/// paths against the manifest's folder); any other file is one flight. The list is sorted by
/// path, without duplicates. Throws std::invalid_argument (missing INPUT, conflicting
/// rockets for one path) and InputError (malformed manifest).
std::vector<BatchFlight> collect_flights(const std::vector<std::string>& inputs);

// --- Results -------------------------------------------------------------------------------

/// Columns of summary.csv (without newline).
std::string summary_header();

/// The summary.csv row of one results.jsonl object (without newline).
std::string summary_row(const nlohmann::ordered_json& result);

/// Histogram of vibration-induced mallaunch rates against the goal (PLplot; .png or .svg).
/// Throws std::invalid_argument (format) or std::runtime_error (cannot write).
void write_mallaunch_histogram(const std::filesystem::path& file, const std::vector<double>& rates_mrad_s,
                               double goal_mrad_s, const std::string& title);

// --- Runs ----------------------------------------------------------------------------------

enum class ProgressMode { kAuto, kBar, kLines, kNone };

struct BatchOptions {
  std::vector<std::string> inputs;
  std::filesystem::path outdir;
  int jobs = 0;               ///< worker threads; 0: all cores
  bool diagnose = false;      ///< also run the discrepancy workflow on each good flight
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

// --- Subcommands (table of cli_fit.cpp) ----------------------------------------------------

int run_batch_command(int argc, char** argv, std::ostream& out, std::ostream& err);
int run_merge_command(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace lever
