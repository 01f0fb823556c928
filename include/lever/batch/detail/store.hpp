#pragma once
// Internal to the batch layer: the files of an output folder at the byte level. Result
// lines are located (file, offset, length) rather than held, read back with pread, and
// streamed into the final files (docs/batch.md, "Never a torn file: the journal").

#include <fcntl.h>
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "lever/batch/work_list.hpp"
#include "lever/io/file.hpp"

namespace lever::detail {

namespace fs = std::filesystem;

std::string errno_text();

/// Where a complete result line is: file (index into the sources), offset, length (no '\n'),
/// and where its summary row is (row_len > 0), so that rebuilding does not parse the line
/// again: in the run's row file (journal-rows.csv), or, in a journal of an older lever-fit,
/// on the line after it, starting with '#'.
struct Loc {
  int src = -1;
  std::uint64_t off = 0;
  std::uint32_t len = 0;
  std::uint32_t row_len = 0;
  int row_src = -1;
  std::uint64_t row_off = 0;
  bool valid() const { return src >= 0; }
};

/// Call fn(line, offset) for every complete ('\n'-terminated) line of the file; returns the
/// offset just past the last complete line (a torn tail after it is ignored).
std::uint64_t scan_lines(int fd, const std::function<void(std::string_view, std::uint64_t)>& fn);

/// The keys of a result line that the batch needs, without building its report.
struct LineKeys {
  std::string path, rel;
  std::optional<std::uint64_t> hash, settings;
  bool ok = false;
};

/// "fnv1a64:<16 hex>" -> the hash; nullopt for anything else.
std::optional<std::uint64_t> parse_hash_text(std::string_view text);

/// The top-level keys of a result line (its report is skipped, not built); nullopt when the
/// line is not a lever-fit batch result.
std::optional<LineKeys> line_keys(std::string_view line);

/// What rebuilding the final files counted.
struct RebuildTotals {
  std::size_t ok = 0, failed = 0;
  std::uint64_t results_hash = 0;  ///< WordHash of results.jsonl's bytes (the done record's check)
  std::vector<double> rates;  ///< finite mallaunch rates of the ok flights
};

/// Count one summary row: ok or failed, and an ok flight's finite mallaunch rate.
void tally(RebuildTotals& totals, std::string_view row);

/// Write OUTDIR/results.jsonl and OUTDIR/summary.csv from the lines at `locs` (in order),
/// read from `fds` (mapped into memory). In windows of lines: the summary rows that were not
/// stored with their line (an earlier results.jsonl, merged folders) are made from the
/// parsed line on `threads` threads, then the window is appended in order.
RebuildTotals rebuild(const std::vector<Loc>& locs, const std::vector<int>& fds, const fs::path& outdir,
                      int threads);

/// Exclusive use of OUTDIR for the run (flock, released when the process ends).
Fd lock_outdir(const fs::path& outdir);

/// Create OUTDIR (and its parents); std::runtime_error when that fails.
void prepare_outdir(const fs::path& outdir);

}  // namespace lever::detail
