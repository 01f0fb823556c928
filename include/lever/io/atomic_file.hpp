#pragma once
// Whole-file writes that a reader never sees half done: the content goes to a temporary
// file in the same folder, is flushed to disk, and is renamed over the target (rename is
// atomic on POSIX file systems). The one home of this rule: every output file of every tool
// (residual CSV, plots through report/plot_session, batch outputs, lever-sim) goes through it.

#include <filesystem>
#include <string>
#include <string_view>

#include "lever/io/file.hpp"

namespace lever {

/// A file replaced atomically and written in pieces (the batch's results.jsonl and
/// summary.csv, any whole-file write): the temporary file of temporary_path_for, appends
/// buffered into large writes, then commit(): fsync, close, rename over the target. Removed
/// again when not committed (an exception, a stop): the target keeps its previous content.
/// Throws std::runtime_error "PATH: cannot WHAT: REASON" (or "PATH: write error: REASON").
class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path target);
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile();
  void append(std::string_view s);
  void commit();

 private:
  void drain();
  [[noreturn]] void fail(const char* what);
  std::filesystem::path target_, tmp_;
  Fd fd_;
  bool committed_ = false;
  std::string buffer_;
};

/// The whole content at once (an AtomicFile of one piece).
void write_file_atomically(const std::filesystem::path& path, std::string_view content);

/// For files another library writes itself (PLplot): a temporary name next to `path`,
/// unique within and across processes ("." + name + ".tmp.PID.N", hidden from globs).
std::filesystem::path temporary_path_for(const std::filesystem::path& path);

/// Rename a finished file that is already on disk (flushed by its writer) over `path`:
/// the batch's journal becoming results.jsonl. std::runtime_error naming `path` on failure.
void rename_into_place(const std::filesystem::path& from, const std::filesystem::path& path);

/// Flush the finished temporary file `tmp` to disk and rename it over `path`. On failure
/// removes `tmp` and throws std::runtime_error naming `path`.
void commit_temporary_file(const std::filesystem::path& tmp, const std::filesystem::path& path);

}  // namespace lever
