#pragma once
// Whole-file writes that a reader never sees half done: the content goes to a temporary
// file in the same folder, is flushed to disk, and is renamed over the target (rename is
// atomic on POSIX file systems). The one home of this rule: every output file of every tool
// (residual CSV, plots through report/plot_session, batch outputs, lever-sim) goes through it.

#include <filesystem>
#include <string_view>

namespace lever {

/// Throws std::runtime_error "PATH: cannot WHAT: REASON" when the file cannot be written.
void write_file_atomically(const std::filesystem::path& path, std::string_view content);

/// For files another library writes itself (PLplot): a temporary name next to `path`,
/// unique within and across processes ("." + name + ".tmp.PID.N", hidden from globs).
std::filesystem::path temporary_path_for(const std::filesystem::path& path);

/// Flush the finished temporary file `tmp` to disk and rename it over `path`. On failure
/// removes `tmp` and throws std::runtime_error naming `path`.
void commit_temporary_file(const std::filesystem::path& tmp, const std::filesystem::path& path);

}  // namespace lever
