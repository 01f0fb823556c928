#pragma once
// Files at the byte level, the one home of each: an owned descriptor, a whole-file read, a
// folder's entries made durable. Atomic replacement is io/atomic_file.hpp.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lever {

/// An open file descriptor, closed on scope exit.
class Fd {
 public:
  Fd() = default;
  explicit Fd(int fd) : fd_(fd) {}
  Fd(Fd&& o) noexcept : fd_(std::exchange(o.fd_, -1)) {}
  Fd& operator=(Fd&& o) noexcept {
    if (this != &o) {
      reset();
      fd_ = std::exchange(o.fd_, -1);
    }
    return *this;
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() { reset(); }
  int get() const { return fd_; }
  explicit operator bool() const { return fd_ >= 0; }
  void reset();
  /// The descriptor, no longer owned: for a close whose failure the caller must see.
  int release() { return std::exchange(fd_, -1); }

 private:
  int fd_ = -1;
};

/// read_whole_file's result when read() itself failed (not an errno value).
inline constexpr int kReadFailed = -1;

/// The whole file into `text` with one open, one fstat and, for a regular file, reads up to
/// the size it had when opened (anything else, a pipe or /proc, until its end): the batch and
/// the single-flight command read thousands of small files, where std::filesystem's stat calls
/// and an ifstream cost more than parsing them. `check_size` (may throw) sees a regular file's
/// size before memory is spent on it. Returns 0, the errno of open/fstat (EISDIR for a
/// folder), or kReadFailed.
int read_whole_file(const std::filesystem::path& path, std::string& text,
                    const std::function<void(std::uintmax_t)>& check_size = {});

/// The whole file, or nullopt when it cannot be read.
std::optional<std::string> try_read_whole_file(const std::filesystem::path& path);

/// The whole input file, else InputError(name, 0, 0, "cannot read file: REASON").
std::string read_input_file(const std::filesystem::path& path, const std::string& name,
                            const std::function<void(std::uintmax_t)>& check_size = {});

/// Write all of `data` (EINTR and short writes continued); std::runtime_error
/// "WHAT: write error: REASON" otherwise.
void write_all(int fd, std::string_view data, const std::filesystem::path& what);

/// Write the pieces, in order, with as few `writev` calls as IOV_MAX allows (EINTR and short
/// writes continued); std::runtime_error naming `what` otherwise. `parts` is used up.
void write_all(int fd, std::vector<std::string_view>& parts, const std::filesystem::path& what);

/// Make a folder's entries (renames, removals) durable; best effort.
void fsync_folder(const std::filesystem::path& dir);

}  // namespace lever
