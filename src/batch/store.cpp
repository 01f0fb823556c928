// The files of a batch output folder at the byte level (detail/store.hpp).
#include "lever/batch/detail/store.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <system_error>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <tbb/info.h>
#include <tbb/parallel_pipeline.h>

#include "lever/batch/batch.hpp"
#include "lever/batch/files.hpp"
#include "lever/error_status.hpp"
#include "lever/batch/summary.hpp"

namespace lever::detail {

using ojson = nlohmann::ordered_json;

std::string errno_text() { return std::strerror(errno); }

std::optional<std::string> read_file(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return std::nullopt;
  std::string data;
  struct stat st {};
  if (::fstat(fd, &st) == 0 && st.st_size > 0) data.reserve(static_cast<std::size_t>(st.st_size));
  char buf[65536];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0) {
      if (errno == EINTR) continue;
      ::close(fd);
      return std::nullopt;
    }
    if (n == 0) break;
    data.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  return data;
}

void write_all(int fd, std::string_view data, const fs::path& what) {
  while (!data.empty()) {
    const ssize_t n = ::write(fd, data.data(), data.size());
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(fmt::format("{}: write error: {}", what.string(), errno_text()));
    }
    data.remove_prefix(static_cast<std::size_t>(n));
  }
}

void fsync_dir(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    (void)::fsync(fd);
    ::close(fd);
  }
}

std::string read_at(int fd, const Loc& loc, std::size_t extra) {
  std::string s(loc.len + extra, '\0');
  std::size_t got = 0;
  while (got < s.size()) {
    const ssize_t n = ::pread(fd, s.data() + got, s.size() - got, static_cast<off_t>(loc.off + got));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw std::runtime_error(fmt::format("cannot read back a result line: {}", n < 0 ? errno_text() : "file shrank"));
    got += static_cast<std::size_t>(n);
  }
  return s;
}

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

/// One line on its way into the final files.
struct RebuildItem {
  std::string line, row;
  bool ok = false;
  double rate = std::nan("");
};

/// The line at `loc`, with its summary row when the journal stored one after it.
std::shared_ptr<RebuildItem> read_item(const Loc& loc, const std::vector<int>& fds) {
  auto item = std::make_shared<RebuildItem>();
  const int fd = fds[static_cast<std::size_t>(loc.src)];
  if (loc.row_len > 0) {
    std::string both = read_at(fd, loc, 2 + loc.row_len);
    item->row = both.substr(loc.len + 2);
    both.resize(loc.len);
    item->line = std::move(both);
  } else {
    item->line = read_at(fd, loc);
  }
  return item;
}

/// Status, rate and (when not stored) the summary row of a line.
void complete_item(RebuildItem& item, std::size_t rate_column) {
  if (!item.row.empty()) {
    const std::vector<std::string> cells = split_csv_cells(item.row);
    item.ok = cells.size() > 2 && cells[2] == "ok";
    if (item.ok && cells.size() > rate_column && !cells[rate_column].empty()) {
      item.rate = std::strtod(cells[rate_column].c_str(), nullptr);
    }
    return;
  }
  const ojson j = ojson::parse(item.line, nullptr, false);
  if (j.is_discarded()) throw std::runtime_error("a stored result line is not valid JSON");
  const SummaryFields fields = summary_fields(j);
  item.row = summary_row(fields);
  item.ok = fields.status == "ok";
  if (item.ok && fields.mallaunch_rate_mrad_s) item.rate = *fields.mallaunch_rate_mrad_s;
}

}  // namespace

RebuildTotals rebuild(const std::vector<Loc>& locs, const std::vector<int>& fds, const fs::path& outdir,
                      tbb::task_arena& arena) {
  AtomicOutput results(outdir / kResultsName);
  AtomicOutput summary(outdir / kSummaryName);
  summary.append(summary_header());
  summary.append("\n");
  RebuildTotals totals;
  static const std::size_t rate_column = [] {
    const std::vector<std::string> names = split_csv_cells(summary_header());
    return static_cast<std::size_t>(std::find(names.begin(), names.end(), "mallaunch_rate_mrad_s") - names.begin());
  }();
  using Item = std::shared_ptr<RebuildItem>;
  std::size_t next = 0;
  const auto read = [&](tbb::flow_control& fc) -> Item {
    if (next == locs.size()) {
      fc.stop();
      return nullptr;
    }
    return read_item(locs[next++], fds);
  };
  const auto complete = [&](Item item) {
    complete_item(*item, rate_column);
    return item;
  };
  const auto write = [&](Item item) {
    results.append(item->line);
    results.append("\n");
    summary.append(item->row);
    summary.append("\n");
    if (!item->ok) {
      ++totals.failed;
      return;
    }
    ++totals.ok;
    if (std::isfinite(item->rate)) totals.rates.push_back(item->rate);
  };
  arena.execute([&] {
    tbb::parallel_pipeline(static_cast<std::size_t>(4 * arena.max_concurrency() + 4),
                           tbb::make_filter<void, Item>(tbb::filter_mode::serial_in_order, read) &
                               tbb::make_filter<Item, Item>(tbb::filter_mode::parallel, complete) &
                               tbb::make_filter<Item, void>(tbb::filter_mode::serial_in_order, write));
  });
  totals.results_hash = results.hash();
  results.commit();
  summary.commit();
  fsync_dir(outdir);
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

int concurrency(int jobs) { return jobs > 0 ? jobs : std::max(1, tbb::info::default_concurrency()); }

}  // namespace lever::detail
