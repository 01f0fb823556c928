#pragma once
// The archive page of a batch (`lever-fit batch --html FILE`, docs/html.md): counts, the
// histogram of the mallaunch rate, and a table of every flight (sortable by any column;
// failures with their one-line error), built from OUTDIR/results.jsonl, the run's one
// record, so that the page shows what the results file holds (same numbers, same order).
// With per_flight, each good flight also gets its fit page (report/html.hpp), linked.

#include <cstddef>
#include <filesystem>
#include <string>

namespace lever {

struct ArchivePageOptions {
  std::filesystem::path page;  ///< the archive page
  /// Also write one fit page per good flight into "<page stem>-flights/", linked from the table.
  bool per_flight = false;
  std::string rocket;  ///< the batch's --rocket (the per-flight pages refit with it)
};

struct ArchivePageStats {
  std::size_t flights = 0, failed = 0, flight_pages = 0;
};

/// Writes the page (and the flight pages) atomically. Throws InputError for an unreadable or
/// malformed results.jsonl line, std::runtime_error when a page cannot be written.
ArchivePageStats write_archive_page(const std::filesystem::path& outdir, const ArchivePageOptions& options);

}  // namespace lever
