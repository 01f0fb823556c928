// The files of a batch output folder at the byte level (detail/store.hpp).
#include "lever/batch/detail/store.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <stdexcept>
#include <system_error>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "lever/batch/batch.hpp"
#include "lever/batch/detail/parallel.hpp"
#include "lever/batch/files.hpp"
#include "lever/error_status.hpp"
#include "lever/io/atomic_file.hpp"
#include "lever/batch/summary.hpp"

namespace lever::detail {

using ojson = nlohmann::ordered_json;

std::string errno_text() { return std::strerror(errno); }

std::uint64_t scan_lines(int fd, const std::function<void(std::string_view, std::uint64_t)>& fn) {
  std::string carry;
  std::uint64_t carry_off = 0, pos = 0, end_complete = 0;
  std::vector<char> buf(1 << 20);
  for (;;) {
    const ssize_t n = ::pread(fd, buf.data(), buf.size(), static_cast<off_t>(pos));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) throw std::runtime_error(fmt::format("cannot read results: {}", errno_text()));
    if (n == 0) break;
    std::string_view chunk(buf.data(), static_cast<std::size_t>(n));
    std::uint64_t chunk_off = pos;
    pos += static_cast<std::uint64_t>(n);
    while (!chunk.empty()) {
      const auto nl = chunk.find('\n');
      if (nl == std::string_view::npos) {
        if (carry.empty()) carry_off = chunk_off;
        carry.append(chunk);
        break;
      }
      if (carry.empty()) {
        fn(chunk.substr(0, nl), chunk_off);
      } else {
        carry.append(chunk.substr(0, nl));
        fn(carry, carry_off);
        carry.clear();
      }
      chunk_off += nl + 1;
      end_complete = chunk_off;
      chunk.remove_prefix(nl + 1);
    }
  }
  return end_complete;
}

std::optional<std::uint64_t> parse_hash_text(std::string_view s) {
  constexpr std::string_view kPrefix = "fnv1a64:";
  if (s.size() != kPrefix.size() + 16 || s.substr(0, kPrefix.size()) != kPrefix) return std::nullopt;
  std::uint64_t h = 0;
  const auto r = std::from_chars(s.data() + kPrefix.size(), s.data() + s.size(), h, 16);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return std::nullopt;
  return h;
}

namespace {
std::optional<std::uint64_t> parse_hash(const ojson& v) {
  if (!v.is_string()) return std::nullopt;
  return parse_hash_text(v.get_ref<const std::string&>());
}
}  // namespace

std::optional<LineKeys> line_keys(std::string_view line) {
  // The report and diagnosis are skipped by the parser callback: only the top keys are kept.
  const ojson j = ojson::parse(
      line.begin(), line.end(),
      [](int depth, ojson::parse_event_t event, ojson& parsed) {
        return !(depth == 1 && event == ojson::parse_event_t::key && (parsed == "report" || parsed == "diagnose"));
      },
      false);
  if (j.is_discarded() || !j.is_object()) return std::nullopt;
  const auto schema = j.find("schema");
  const auto path = j.find("path");
  const auto status = j.find("status");
  if (schema == j.end() || *schema != kBatchSchema || path == j.end() || !path->is_string() || status == j.end()) {
    return std::nullopt;
  }
  LineKeys k;
  k.path = path->get<std::string>();
  if (const auto rel = j.find("rel"); rel != j.end() && rel->is_string()) k.rel = rel->get<std::string>();
  k.ok = *status == "ok";
  if (const auto h = j.find("hash"); h != j.end()) k.hash = parse_hash(*h);
  if (const auto s = j.find("settings"); s != j.end()) k.settings = parse_hash(*s);
  return k;
}

namespace {

/// A source file mapped read-only (nothing mapped for an absent or empty file).
class Mapping {
 public:
  explicit Mapping(int fd) {
    struct stat st {};
    if (fd < 0 || ::fstat(fd, &st) != 0 || st.st_size <= 0) return;
    void* p = ::mmap(nullptr, static_cast<std::size_t>(st.st_size), PROT_READ, MAP_PRIVATE, fd, 0);
    if (p == MAP_FAILED) throw std::runtime_error(fmt::format("cannot map results: {}", errno_text()));
    data_ = static_cast<const char*>(p);
    size_ = static_cast<std::size_t>(st.st_size);
    (void)::madvise(p, size_, MADV_SEQUENTIAL);
  }
  Mapping(const Mapping&) = delete;
  Mapping& operator=(const Mapping&) = delete;
  Mapping(Mapping&& o) noexcept
      : data_(std::exchange(o.data_, nullptr)), size_(std::exchange(o.size_, 0)), released_(o.released_) {}
  ~Mapping() {
    if (data_ != nullptr) ::munmap(const_cast<char*>(data_), size_);
  }
  /// Let the pages before `off` go (they stay in the page cache): what is rebuilt no longer
  /// counts in the resident set, which then stays that of a window, not of the whole file.
  void release_before(std::uint64_t off) {
    static const std::uint64_t page = static_cast<std::uint64_t>(::sysconf(_SC_PAGESIZE));
    const std::uint64_t end = std::min<std::uint64_t>(off, size_) / page * page;
    if (data_ == nullptr || end <= released_) return;
    (void)::madvise(const_cast<char*>(data_) + released_, end - released_, MADV_DONTNEED);
    released_ = end;
  }
  /// `len` bytes at `off`; std::runtime_error when the file is shorter.
  std::string_view at(std::uint64_t off, std::size_t len) const {
    if (off > size_ || len > size_ - off) throw std::runtime_error("cannot read back a result line: file shrank");
    return {data_ + off, len};
  }

 private:
  const char* data_ = nullptr;
  std::size_t size_ = 0;
  std::uint64_t released_ = 0;
};

/// Cell `k` of a summary row as written (quotes kept): only for cells that are never quoted.
std::string_view raw_cell(std::string_view row, std::size_t k) {
  std::size_t i = 0;
  for (std::size_t cell = 0; i <= row.size(); ++cell) {
    std::size_t end = i;
    if (end < row.size() && row[end] == '"') {
      for (++end; end < row.size(); ++end) {
        if (row[end] != '"') continue;
        if (end + 1 < row.size() && row[end + 1] == '"') {
          ++end;
          continue;
        }
        ++end;
        break;
      }
    }
    end = std::min(row.find(',', end), row.size());
    if (cell == k) return row.substr(i, end - i);
    i = end + 1;
  }
  return {};
}

/// The summary row of a line stored without one: made from its parsed JSON.
std::string row_from_line(std::string_view line) {
  const ojson j = ojson::parse(line, nullptr, false);
  if (j.is_discarded()) throw std::runtime_error("a stored result line is not valid JSON");
  return summary_row(summary_fields(j));
}

/// The column of the mallaunch rate in summary.csv.
std::size_t rate_column() {
  static const std::size_t column = [] {
    const std::vector<std::string> names = split_csv_cells(summary_header());
    return static_cast<std::size_t>(std::find(names.begin(), names.end(), "mallaunch_rate_mrad_s") - names.begin());
  }();
  return column;
}

}  // namespace

void tally(RebuildTotals& totals, std::string_view row) {
  const std::size_t rate_at = rate_column();
  if (raw_cell(row, 2) != "ok") {
    ++totals.failed;
    return;
  }
  ++totals.ok;
  const std::string_view rate = raw_cell(row, rate_at);
  double v = 0.0;
  if (!rate.empty() && std::from_chars(rate.data(), rate.data() + rate.size(), v).ec == std::errc() && std::isfinite(v)) {
    totals.rates.push_back(v);
  }
}

namespace {

/// Lines rebuilt per window: bounds the rows held while they are made in parallel.
constexpr std::size_t kRebuildWindow = 2048;

/// [w * sources + src]: the lowest offset source `src` is still read at from window w on
/// (journal lines are nearly in path order), so that the pages below it can be let go once
/// window w - 1 is written. One entry more for "after the last window" (none).
std::vector<std::uint64_t> lowest_offsets(const std::vector<Loc>& locs, std::size_t sources) {
  const std::size_t windows = (locs.size() + kRebuildWindow - 1) / kRebuildWindow;
  std::vector<std::uint64_t> low((windows + 1) * sources, std::numeric_limits<std::uint64_t>::max());
  for (std::size_t k = 0; k < locs.size(); ++k) {
    std::uint64_t& v = low[k / kRebuildWindow * sources + static_cast<std::size_t>(locs[k].src)];
    v = std::min(v, locs[k].off);
    if (locs[k].row_len > 0) {
      std::uint64_t& r = low[k / kRebuildWindow * sources + static_cast<std::size_t>(locs[k].row_src)];
      r = std::min(r, locs[k].row_off);
    }
  }
  for (std::size_t w = windows; w-- > 0;) {
    for (std::size_t src = 0; src < sources; ++src) {
      low[w * sources + src] = std::min(low[w * sources + src], low[(w + 1) * sources + src]);
    }
  }
  return low;
}

}  // namespace

RebuildTotals rebuild(const std::vector<Loc>& locs, const std::vector<int>& fds, const fs::path& outdir,
                      int threads) {
  std::vector<Mapping> maps;
  maps.reserve(fds.size());
  for (const int fd : fds) maps.emplace_back(fd);
  AtomicFile results(outdir / kResultsName), summary(outdir / kSummaryName);
  WordHash results_hash;  // of results.jsonl's bytes, for done.json
  const auto append_result = [&](std::string_view s) {
    results_hash.update(s);
    results.append(s);
  };
  summary.append(summary_header());
  summary.append("\n");
  RebuildTotals totals;
  const std::vector<std::uint64_t> low = lowest_offsets(locs, fds.size());
  std::vector<std::size_t> unrowed;  // window positions whose row is made here
  std::vector<std::string> made;
  for (std::size_t w = 0; w < locs.size(); w += kRebuildWindow) {
    const std::size_t end = std::min(locs.size(), w + kRebuildWindow);
    const auto line_of = [&](const Loc& loc) { return maps[static_cast<std::size_t>(loc.src)].at(loc.off, loc.len); };
    unrowed.clear();
    for (std::size_t k = w; k < end; ++k) {
      if (locs[k].row_len == 0) unrowed.push_back(k);
    }
    made.assign(unrowed.size(), std::string());
    if (!unrowed.empty()) {
      parallel_indices(unrowed.size(), threads, [&](std::size_t i) { made[i] = row_from_line(line_of(locs[unrowed[i]])); });
    }
    std::size_t next_made = 0;
    for (std::size_t k = w; k < end; ++k) {
      const Loc& loc = locs[k];
      const std::string_view row = loc.row_len > 0 ? maps[static_cast<std::size_t>(loc.row_src)].at(loc.row_off, loc.row_len)
                                                   : std::string_view(made[next_made++]);
      append_result(line_of(loc));
      append_result("\n");
      summary.append(row);
      summary.append("\n");
      tally(totals, row);
    }
    for (std::size_t src = 0; src < maps.size(); ++src) maps[src].release_before(low[(w / kRebuildWindow + 1) * fds.size() + src]);
  }
  totals.results_hash = results_hash.value();
  results.commit();
  summary.commit();
  fsync_folder(outdir);
  return totals;
}

Fd lock_outdir(const fs::path& outdir) {
  const fs::path p = outdir / kLockName;
  Fd fd(::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644));
  if (!fd) throw UsageError(fmt::format("{}: cannot create: {}", p.string(), errno_text()));
  if (::flock(fd.get(), LOCK_EX | LOCK_NB) != 0) {
    throw UsageError(
        fmt::format("{}: another lever-fit batch or merge is writing to this folder", outdir.string()));
  }
  return fd;
}

void prepare_outdir(const fs::path& outdir) {
  std::error_code ec;
  fs::create_directories(outdir, ec);
  if (ec || !fs::is_directory(outdir)) {
    throw UsageError(fmt::format("{}: cannot create the output folder{}", outdir.string(),
                                         ec ? ": " + ec.message() : std::string()));
  }
}

}  // namespace lever::detail
