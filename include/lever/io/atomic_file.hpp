#pragma once
// Whole-file writes that a reader never sees half done: the content goes to a temporary
// file in the same folder, is flushed to disk, and is renamed over the target (rename is
// atomic on POSIX file systems).

#include <filesystem>
#include <string_view>

namespace lever {

/// Throws std::runtime_error naming the path when the file cannot be written.
void write_file_atomically(const std::filesystem::path& path, std::string_view content);

}  // namespace lever
