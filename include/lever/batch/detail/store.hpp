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

/// Write all of `data` (EINTR retried); std::runtime_error naming `what` otherwise.
void write_all(int fd, std::string_view data, const fs::path& what);

/// Write the pieces, in order, with as few `writev` calls as IOV_MAX allows (EINTR and short
/// writes continued); std::runtime_error naming `what` otherwise. `parts` is used up.
void write_all(int fd, std::vector<std::string_view>& parts, const fs::path& what);

/// A file written in pieces, visible under its name only once complete: temporary file in
/// the same folder, fsync, rename. Removed again when not committed. With `hashed`, the
/// WordHash of its bytes is kept as they are appended (results.jsonl's, for done.json).
class AtomicOutput {
 public:
  explicit AtomicOutput(fs::path target, bool hashed = false) : target_(std::move(target)), hashed_(hashed) {
    tmp_ = target_.parent_path() / fmt::format(".{}.tmp.{}", target_.filename().string(), ::getpid());
    fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd_ < 0) throw std::runtime_error(fmt::format("{}: cannot create: {}", tmp_.string(), errno_text()));
    buffer_.reserve(kBuffer + 65536);
  }
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;
  ~AtomicOutput() {
    if (fd_ >= 0) ::close(fd_);
    if (!committed_) ::unlink(tmp_.c_str());
  }
  void append(std::string_view s) {
    if (hashed_) hash_.update(s);
    buffer_ += s;
    if (buffer_.size() >= kBuffer) drain();
  }
  void commit() {
    drain();
    if (::fsync(fd_) != 0) throw std::runtime_error(fmt::format("{}: cannot flush: {}", tmp_.string(), errno_text()));
    const int fd = fd_;
    fd_ = -1;
    if (::close(fd) != 0) throw std::runtime_error(fmt::format("{}: cannot close: {}", tmp_.string(), errno_text()));
    if (::rename(tmp_.c_str(), target_.c_str()) != 0) {
      throw std::runtime_error(fmt::format("{}: cannot rename into place: {}", target_.string(), errno_text()));
    }
    committed_ = true;
  }
  /// WordHash of everything appended (when hashed).
  std::uint64_t hash() const { return hash_.value(); }

 private:
  static constexpr std::size_t kBuffer = 1 << 20;
  void drain() {
    write_all(fd_, buffer_, tmp_);
    buffer_.clear();
  }
  fs::path target_, tmp_;
  bool hashed_ = false;
  int fd_ = -1;
  bool committed_ = false;
  std::string buffer_;
  WordHash hash_;
};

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
