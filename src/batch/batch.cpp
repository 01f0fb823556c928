// Batch refits of archived flights (batch.hpp; design and file formats in docs/batch.md).
//
// Flow of a run:
//   1. the work list: INPUTs expanded, sorted by path, cut to the shard;
//   2. with --resume, the complete lines of OUTDIR/results.jsonl and OUTDIR/journal.jsonl
//      (a killed run's) are indexed by flight: (file, offset, length, hashes, status);
//   3. the flights are processed in parallel (TBB); each worker hashes the file, reuses an
//      ok result with the same hashes or runs run_fit (the single-flight `--json` path) and
//      hands the finished line to the main thread, which appends it to the journal (one
//      write per ~0.1 s, fdatasync about once a second) and draws the progress;
//   4. after the last flight or a stop, results.jsonl and summary.csv are rebuilt in path
//      order from the lines' locations (streamed through a TBB pipeline, never all held),
//      written to temporary files, fsynced and renamed; then the journal is removed.
#include "lever/batch/batch.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <csignal>
#include <cstring>
#include <exception>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <ostream>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <unordered_map>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <tbb/blocked_range.h>
#include <tbb/info.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>

#include "lever/app/cli_fit.hpp"
#include "lever/estimation/discrepancy.hpp"
#include "lever/errors.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/io/lever_csv.hpp"
#include "lever/batch/completeness.hpp"
#include "lever/batch/progress.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/plot_session.hpp"
// The histogram draws through report's PLplot table (PLplot is loaded on demand); batch's
// split moves it to src/report/plot_histogram.cpp.
#include "../report/plplot_api.hpp"

namespace lever {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

namespace {

constexpr const char* kResultsName = "results.jsonl";
constexpr const char* kSummaryName = "summary.csv";
constexpr const char* kJournalName = "journal.jsonl";
constexpr const char* kLockName = ".lever-batch.lock";
constexpr std::size_t kMaxPrintedErrors = 20;

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::string errno_text() { return std::strerror(errno); }

/// The whole file, or nullopt when it cannot be read.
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

/// A file written in pieces, visible under its name only once complete: temporary file in
/// the same folder, fsync, rename. Removed again when not committed.
class AtomicOutput {
 public:
  explicit AtomicOutput(fs::path target) : target_(std::move(target)) {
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
    hash_ = fnv1a64(s, hash_);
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
  /// FNV-1a 64 of everything appended.
  std::uint64_t hash() const { return hash_; }

 private:
  static constexpr std::size_t kBuffer = 1 << 20;
  void drain() {
    write_all(fd_, buffer_, tmp_);
    buffer_.clear();
  }
  fs::path target_, tmp_;
  int fd_ = -1;
  bool committed_ = false;
  std::string buffer_;
  std::uint64_t hash_ = kFnvOffset;
};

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
  void reset() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

 private:
  int fd_ = -1;
};

// --- Result lines ----------------------------------------------------------------------------

/// Where a complete result line is: file (index into the sources), offset, length (no '\n').
/// In the journal a result line may be followed by its summary row, on a line of its own
/// starting with '#' (row_len > 0): rebuilding then needs no parsing.
struct Loc {
  int src = -1;
  std::uint64_t off = 0;
  std::uint32_t len = 0;
  std::uint32_t row_len = 0;  ///< the row is at off + len + 2 ("\n#")
  bool valid() const { return src >= 0; }
};

std::string read_at(int fd, const Loc& loc, std::size_t extra = 0) {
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

/// Call fn(line, offset) for every complete ('\n'-terminated) line of the file; returns the
/// offset just past the last complete line (a torn tail after it is ignored).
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

/// The keys of a result line that the batch needs, without building its report.
struct LineKeys {
  std::string path, rel;
  std::optional<std::uint64_t> hash, settings;
  bool ok = false;
};

std::optional<std::uint64_t> parse_hash(const ojson& v) {
  if (!v.is_string()) return std::nullopt;
  const std::string& s = v.get_ref<const std::string&>();
  constexpr std::string_view kPrefix = "fnv1a64:";
  if (s.size() != kPrefix.size() + 16 || s.compare(0, kPrefix.size(), kPrefix) != 0) return std::nullopt;
  std::uint64_t h = 0;
  const auto r = std::from_chars(s.data() + kPrefix.size(), s.data() + s.size(), h, 16);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return std::nullopt;
  return h;
}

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

ojson num(double v) { return std::isfinite(v) ? ojson(v) : ojson(nullptr); }

// --- Rockets -----------------------------------------------------------------------------------

bool is_preset(const std::string& name) {
  static const std::vector<std::string> presets = preset_names();
  return std::find(presets.begin(), presets.end(), name) != presets.end();
}

/// Fingerprints of the rocket definitions the flights use, so that --resume refits a flight
/// whose rocket file (or preset) changed. Cached per definition; thread-safe.
class RocketFingerprints {
 public:
  std::uint64_t get(const std::string& ref, const fs::path& base) {
    if (ref.empty()) return fnv1a64("rocket:none");
    std::string key;
    if (is_preset(ref)) {
      key = "preset:" + ref;
    } else {
      fs::path p(ref);
      if (p.is_relative() && !base.empty()) p = base / p;
      key = "file:" + p.lexically_normal().generic_string();
    }
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      if (const auto it = cache_.find(key); it != cache_.end()) return it->second;
    }
    std::uint64_t h = fnv1a64(key);
    if (is_preset(ref)) {
      const Rocket r = rocket_preset(ref);
      const auto body = [](const RigidBody& b) {
        return fmt::format("{} {} {} {} {} {}", b.mass_kg, b.axial_inertia_kg_m2, b.transverse_inertia_kg_m2, b.r_m,
                           b.l_m, b.radius_m);
      };
      h = fnv1a64(fmt::format("|{}|{}|{}|{} {} {} {}", r.name, body(r.body1), body(r.body2), r.stiffness_N_m_per_rad,
                              r.damping_N_m_s_per_rad, r.thrust_N, r.spin_rate_rad_s),
                  h);
    } else if (const auto text = read_file(key.substr(5))) {
      h = fnv1a64(*text, fnv1a64("|content|", h));
    } else {
      h = fnv1a64("|unreadable", h);
    }
    const std::lock_guard<std::mutex> lock(mutex_);
    cache_.emplace(key, h);
    return h;
  }

 private:
  std::mutex mutex_;
  std::unordered_map<std::string, std::uint64_t> cache_;
};

/// The `# rocket:` value of a lever-csv text (metadata lines before the header), or "".
std::string header_rocket(std::string_view text) {
  std::size_t pos = 0;
  while (pos < text.size()) {
    const auto eol = text.find('\n', pos);
    std::string_view line = trim(text.substr(pos, eol == std::string_view::npos ? std::string_view::npos : eol - pos));
    pos = eol == std::string_view::npos ? text.size() : eol + 1;
    if (line.empty()) continue;
    if (line.front() != '#') break;
    line = trim(line.substr(1));
    const auto colon = line.find(':');
    if (colon == std::string_view::npos) continue;
    if (trim(line.substr(0, colon)) == "rocket") return std::string(trim(line.substr(colon + 1)));
  }
  return {};
}

// --- One flight -----------------------------------------------------------------------------

struct FlightOutcome {
  std::string line;   ///< the results.jsonl line, no newline
  std::string row;    ///< its summary.csv row, no newline
  bool ok = false;
  std::string error;  ///< one line, for standard error
};

/// The members of a report that summary_row() and the line's label read, parsed from its
/// text; the rest (covariance, autocorrelations, modes, ...) is skipped without being built.
ojson parse_summary_fields(const std::string& text) {
  std::vector<std::string> path;  // keys from the top object down to the current one
  const auto keep = [&path](std::size_t depth, const std::string& key) {
    const std::string_view parent = depth >= 2 ? std::string_view(path[depth - 2]) : std::string_view();
    const std::string_view grand = depth >= 3 ? std::string_view(path[depth - 3]) : std::string_view();
    switch (depth) {
      case 1:
        return key == "input" || key == "estimates" || key == "sigma_basis" || key == "mallaunch" ||
               key == "residuals" || key == "warnings";
      case 2:
        if (parent == "input") return key == "flight" || key == "pitch_samples" || key == "yaw_samples";
        if (parent == "mallaunch")
          return key == "rate_mrad_s" || key == "exceeds_goal" || key == "misalignment_rate_mrad_s" || key == "goal_mrad_s";
        if (parent == "residuals") return key == "pitch_rms_mrad" || key == "yaw_rms_mrad" || key == "ljung_box";
        return true;
      case 3:
        if (grand == "estimates") return key == "value" || key == "sigma";
        if (parent == "ljung_box") return key == "p_value";
        return true;
      default:
        return true;
    }
  };
  ojson j = ojson::parse(
      text,
      [&](int depth, ojson::parse_event_t event, ojson& parsed) {
        if (event != ojson::parse_event_t::key || depth < 1) return true;
        const auto d = static_cast<std::size_t>(depth);
        path.resize(d);
        path[d - 1] = parsed.get<std::string>();
        return keep(d, path[d - 1]);
      },
      false);
  return j;
}

/// Compact JSON from nlohmann's indented output: whitespace outside strings removed, which
/// gives exactly its compact dump (so the report is not parsed and printed a second time).
std::string minify_json(std::string_view text) {
  std::string out(text.size(), '\0');
  char* o = out.data();
  bool in_string = false, escaped = false;
  for (const char c : text) {
    if (in_string) {
      *o++ = c;
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
      *o++ = c;
    } else if (c != ' ' && c != '\n' && c != '\r' && c != '\t') {
      *o++ = c;
    }
  }
  out.resize(static_cast<std::size_t>(o - out.data()));
  return out;
}

constexpr auto kDumpReplace = ojson::error_handler_t::replace;

/// The fields of a result line before its report.
ojson result_head(const BatchFlight& f, const std::string& label, const std::optional<std::string>& bytes,
                  std::uint64_t settings, const std::string& rocket_ref, int status, const std::string& error) {
  ojson j;
  j["schema"] = kBatchSchema;
  j["path"] = f.path;
  j["rel"] = f.rel;
  j["flight"] = label;
  j["hash"] = bytes ? ojson(hash_string(fnv1a64(*bytes))) : ojson(nullptr);
  j["settings"] = hash_string(settings);
  j["rocket"] = rocket_ref;
  j["status"] = status == kExitOk ? "ok" : "error";
  j["exit_status"] = status;
  j["error"] = status == kExitOk ? ojson(nullptr) : ojson(error);
  return j;
}

/// The line `head + report + diagnose` (report given as compact text) and its summary row.
FlightOutcome finish_outcome(ojson head, const std::string& report_text, ojson report, ojson diag) {
  FlightOutcome o;
  o.ok = head["status"] == "ok";
  if (!o.ok) o.error = head["error"].get<std::string>();
  o.line = head.dump(-1, ' ', false, kDumpReplace);
  o.line.pop_back();  // the closing brace
  o.line += ",\"report\":";
  o.line += report_text;
  o.line += ",\"diagnose\":";
  o.line += diag.dump(-1, ' ', false, kDumpReplace);
  o.line += '}';
  head["report"] = std::move(report);
  head["diagnose"] = std::move(diag);
  o.row = summary_row(head);
  return o;
}

/// The first line of a tool's error output without the program prefix.
std::string error_line(const std::string& text) {
  std::string_view s(text);
  s = s.substr(0, s.find('\n'));
  const std::string prefix = std::string(kProgramName) + ": ";
  if (s.substr(0, prefix.size()) == prefix) s.remove_prefix(prefix.size());
  return std::string(trim(s));
}

ojson diagnose_json(const BatchFlight& f, const std::string& bytes, const std::string& rocket_arg) {
  const LeverRecord record = parse_lever_csv(bytes, f.path);
  const Rocket rocket = rocket_for_record(rocket_arg, record.rocket_ref, f.path);
  const DiagnoseResult d = diagnose(rocket, select_samples(record));
  const ExtendedFit& base = d.steps.front().fit;
  const ExtendedFit& last = d.final_step().fit;
  return ojson{{"effects_found", d.effects_found},
               {"vibration_rate_mrad_s", num(d.vibration_rate_mrad_s.norm())},
               {"vibration_rate_sigma_mrad_s", num(d.vibration_rate_sigma_mrad_s)},
               {"other_rate_mrad_s", num(d.other_rate_mrad_s.norm())},
               {"base_whiteness_p", num(base.whiteness_p)},
               {"final_whiteness_p", num(last.whiteness_p)},
               {"base_noise_mrad", num(base.noise_mrad)},
               {"final_noise_mrad", num(last.noise_mrad)}};
}

FlightOutcome process_flight(const BatchFlight& f, const std::optional<std::string>& bytes, std::uint64_t settings,
                             const std::string& rocket_arg, const std::string& rocket_ref, bool with_diagnose) {
  FitCommand cmd;
  cmd.data_path = f.path;
  cmd.rocket = rocket_arg;
  cmd.json = true;
  std::ostringstream out, err;
  int status = run_fit(cmd, out, err);
  ojson report(nullptr), diag(nullptr);
  std::string error;
  const std::string text = status == kExitOk ? out.str() : std::string();
  if (status == kExitOk) {
    report = parse_summary_fields(text);
    if (report.is_discarded()) {
      status = kExitFit;
      error = fmt::format("{}: internal error: the report is not valid JSON", f.path);
      report = nullptr;
    }
  } else {
    error = error_line(err.str());
    if (error.empty()) error = fmt::format("{}: failed with exit status {}", f.path, status);
  }
  if (status == kExitOk && with_diagnose) {
    try {
      diag = diagnose_json(f, bytes.value_or(std::string()), rocket_arg);
    } catch (const std::exception& e) {
      status = kExitFit;
      std::string what = e.what();
      std::replace(what.begin(), what.end(), '\n', ' ');
      error = fmt::format("{}: diagnose failed: {}", f.path, what);
    }
  }
  std::string label = f.flight;
  if (label.empty() && report.is_object()) label = report["input"].value("flight", std::string());
  // A report is kept when the fit succeeded, even if --diagnose then failed.
  const std::string report_text = report.is_object() ? minify_json(text) : std::string("null");
  return finish_outcome(result_head(f, label, bytes, settings, rocket_ref, status, error), report_text,
                        std::move(report), std::move(diag));
}

// --- Summary CSV -----------------------------------------------------------------------------

std::string csv_cell(std::string_view s) {
  if (s.find_first_of(",\"\n\r") == std::string_view::npos) return std::string(s);
  std::string q = "\"";
  for (const char c : s) {
    if (c == '"') q += '"';
    q += c == '\n' || c == '\r' ? ' ' : c;
  }
  return q + "\"";
}

std::string num_cell(const ojson* v) {
  if (v == nullptr || !v->is_number()) return {};
  if (v->is_number_integer()) return v->dump();
  return fmt::format("{}", v->get<double>());
}

const ojson* at(const ojson& j, std::initializer_list<const char*> keys) {
  const ojson* p = &j;
  for (const char* k : keys) {
    if (!p->is_object()) return nullptr;
    const auto it = p->find(k);
    if (it == p->end()) return nullptr;
    p = &*it;
  }
  return p;
}

std::string param_key(int j) {
  std::string unit = param_units()[static_cast<std::size_t>(j)];
  std::replace(unit.begin(), unit.end(), '/', '_');
  return param_names()[static_cast<std::size_t>(j)] + "_" + unit;
}

std::string param_sigma_key(int j) {
  std::string unit = param_units()[static_cast<std::size_t>(j)];
  std::replace(unit.begin(), unit.end(), '/', '_');
  return param_names()[static_cast<std::size_t>(j)] + "_sigma_" + unit;
}

/// Magnitude of the mallaunch rate of an ok result line, NaN otherwise.
double mallaunch_rate(const ojson& result) {
  const ojson* v = at(result, {"report", "mallaunch", "rate_mrad_s", "value"});
  return v != nullptr && v->is_number() ? v->get<double>() : std::nan("");
}

std::vector<std::string> split_csv(std::string_view line);

// --- Rebuilding the final files ------------------------------------------------------------

struct RebuildTotals {
  std::size_t ok = 0, failed = 0;
  std::uint64_t results_hash = 0;  ///< of results.jsonl's bytes (the done record's check)
  std::vector<double> rates;  ///< finite mallaunch rates of the ok flights
  double goal_mrad_s = 10.0;
};

/// Write OUTDIR/results.jsonl and OUTDIR/summary.csv from the lines at `locs` (in order),
/// reading them from `fds`. Streamed through a pipeline: read (in order) -> parse and make
/// the summary row (parallel) -> write (in order).
RebuildTotals rebuild(const std::vector<Loc>& locs, const std::vector<int>& fds, const fs::path& outdir,
                      tbb::task_arena& arena) {
  AtomicOutput results(outdir / kResultsName);
  AtomicOutput summary(outdir / kSummaryName);
  summary.append(summary_header());
  summary.append("\n");
  RebuildTotals totals;
  const std::size_t rate_column = [] {
    const std::vector<std::string> names = split_csv(summary_header());
    return static_cast<std::size_t>(std::find(names.begin(), names.end(), "mallaunch_rate_mrad_s") - names.begin());
  }();
  struct Item {
    std::string line, row;
    bool ok = false;
    double rate = std::nan("");
    double goal = std::nan("");
  };
  std::size_t next = 0;
  arena.execute([&] {
    tbb::parallel_pipeline(
        static_cast<std::size_t>(4 * arena.max_concurrency() + 4),
        tbb::make_filter<void, std::shared_ptr<Item>>(
            tbb::filter_mode::serial_in_order,
            [&](tbb::flow_control& fc) -> std::shared_ptr<Item> {
              if (next == locs.size()) {
                fc.stop();
                return nullptr;
              }
              const Loc& loc = locs[next++];
              auto item = std::make_shared<Item>();
              if (loc.row_len > 0) {
                std::string both = read_at(fds[static_cast<std::size_t>(loc.src)], loc, 2 + loc.row_len);
                item->row = both.substr(loc.len + 2);
                both.resize(loc.len);
                item->line = std::move(both);
              } else {
                item->line = read_at(fds[static_cast<std::size_t>(loc.src)], loc);
              }
              return item;
            }) &
            tbb::make_filter<std::shared_ptr<Item>, std::shared_ptr<Item>>(
                tbb::filter_mode::parallel,
                [&](std::shared_ptr<Item> item) {
                  if (!item->row.empty()) {
                    // Status and rate from the stored row.
                    const std::vector<std::string> cells = split_csv(item->row);
                    item->ok = cells.size() > 2 && cells[2] == "ok";
                    if (item->ok && cells.size() > rate_column && !cells[rate_column].empty()) {
                      item->rate = std::strtod(cells[rate_column].c_str(), nullptr);
                    }
                    return item;
                  }
                  const ojson j = ojson::parse(item->line, nullptr, false);
                  if (j.is_discarded()) throw std::runtime_error("a stored result line is not valid JSON");
                  item->row = summary_row(j);
                  item->ok = j.value("status", std::string()) == "ok";
                  if (item->ok) {
                    item->rate = mallaunch_rate(j);
                    if (const ojson* g = at(j, {"report", "mallaunch", "goal_mrad_s"}); g && g->is_number())
                      item->goal = g->get<double>();
                  }
                  return item;
                }) &
            tbb::make_filter<std::shared_ptr<Item>, void>(tbb::filter_mode::serial_in_order,
                                                          [&](std::shared_ptr<Item> item) {
                                                            results.append(item->line);
                                                            results.append("\n");
                                                            summary.append(item->row);
                                                            summary.append("\n");
                                                            if (item->ok) {
                                                              ++totals.ok;
                                                              if (std::isfinite(item->rate)) totals.rates.push_back(item->rate);
                                                              if (std::isfinite(item->goal)) totals.goal_mrad_s = item->goal;
                                                            } else {
                                                              ++totals.failed;
                                                            }
                                                          }));
  });
  totals.results_hash = results.hash();
  results.commit();
  summary.commit();
  fsync_dir(outdir);
  return totals;
}

// --- Signals ---------------------------------------------------------------------------------

std::atomic<int> g_stop_signal{0};

extern "C" void lever_batch_on_signal(int sig) { g_stop_signal.store(sig); }

/// SIGINT and SIGTERM set the stop flag for the duration of a run; a second signal gets the
/// default action (SA_RESETHAND), so a stuck run can still be killed.
class SignalGuard {
 public:
  explicit SignalGuard(bool active) : active_(active) {
    g_stop_signal.store(0);
    if (!active_) return;
    struct sigaction sa {};
    sa.sa_handler = lever_batch_on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART | SA_RESETHAND;
    ::sigaction(SIGINT, &sa, &old_int_);
    ::sigaction(SIGTERM, &sa, &old_term_);
  }
  SignalGuard(const SignalGuard&) = delete;
  SignalGuard& operator=(const SignalGuard&) = delete;
  ~SignalGuard() {
    if (!active_) return;
    ::sigaction(SIGINT, &old_int_, nullptr);
    ::sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  bool active_;
  struct sigaction old_int_ {};
  struct sigaction old_term_ {};
};

const char* signal_name(int sig) {
  switch (sig) {
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    default: return "a signal";
  }
}

/// Exclusive use of OUTDIR for the run (flock, released when the process ends).
Fd lock_outdir(const fs::path& outdir) {
  const fs::path p = outdir / kLockName;
  Fd fd(::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644));
  if (!fd) throw std::runtime_error(fmt::format("{}: cannot create: {}", p.string(), errno_text()));
  if (::flock(fd.get(), LOCK_EX | LOCK_NB) != 0) {
    throw std::invalid_argument(
        fmt::format("{}: another lever-fit batch or merge is writing to this folder", outdir.string()));
  }
  return fd;
}

void prepare_outdir(const fs::path& outdir) {
  std::error_code ec;
  fs::create_directories(outdir, ec);
  if (ec || !fs::is_directory(outdir)) {
    throw std::runtime_error(fmt::format("{}: cannot create the output folder{}", outdir.string(),
                                         ec ? ": " + ec.message() : std::string()));
  }
}

Progress::Style progress_style(ProgressMode mode, const std::ostream& err) {
  switch (mode) {
    case ProgressMode::kBar: return Progress::Style::kBar;
    case ProgressMode::kLines: return Progress::Style::kLines;
    case ProgressMode::kNone: return Progress::Style::kNone;
    case ProgressMode::kAuto: break;
  }
  return (&err == &std::cerr || &err == &std::clog) && ::isatty(STDERR_FILENO) ? Progress::Style::kBar
                                                                                : Progress::Style::kLines;
}

int concurrency(int jobs) { return jobs > 0 ? jobs : std::max(1, tbb::info::default_concurrency()); }

std::string rate_text(double n, double seconds) {
  return seconds > 0.0 ? fmt::format("{:.0f} flights/s", n / seconds) : std::string("-");
}

void maybe_plot(const fs::path& plot, const RebuildTotals& t, const std::string& title) {
  if (plot.empty()) return;
  write_mallaunch_histogram(plot, t.rates, t.goal_mrad_s, title);
}

bool iequals_ext(const fs::path& p, std::string_view ext) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e == ext;
}

void check_summary_plot_name(const fs::path& plot) {
  if (!plot.empty() && !iequals_ext(plot, ".png") && !iequals_ext(plot, ".svg")) {
    throw std::invalid_argument(
        fmt::format("--summary-plot: {}: unsupported format (use a .png or .svg file name)", plot.string()));
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Public helpers

std::string hash_string(std::uint64_t h) { return fmt::format("fnv1a64:{:016x}", h); }

ShardSpec parse_shard(std::string_view text) {
  const auto bad = [&]() -> ShardSpec {
    throw std::invalid_argument(fmt::format("--shard: '{}' is not I/N with 1 <= I <= N (e.g. 3/8)", text));
  };
  const auto slash = text.find('/');
  if (slash == std::string_view::npos) return bad();
  ShardSpec s;
  const std::string_view a = text.substr(0, slash), b = text.substr(slash + 1);
  const auto ra = std::from_chars(a.data(), a.data() + a.size(), s.index);
  const auto rb = std::from_chars(b.data(), b.data() + b.size(), s.count);
  if (a.empty() || b.empty() || ra.ec != std::errc() || ra.ptr != a.data() + a.size() || rb.ec != std::errc() ||
      rb.ptr != b.data() + b.size() || s.count < 1 || s.index < 1 || s.index > s.count) {
    return bad();
  }
  return s;
}

int shard_of(std::string_view relative_path, int count) {
  // splitmix64's finalizer spreads FNV's low bits, which alone follow the last characters.
  std::uint64_t x = fnv1a64(relative_path);
  x ^= x >> 30;
  x *= 0xbf58476d1ce4e5b9ull;
  x ^= x >> 27;
  x *= 0x94d049bb133111ebull;
  x ^= x >> 31;
  return static_cast<int>(x % static_cast<std::uint64_t>(std::max(count, 1))) + 1;
}

int BatchStats::exit_status() const {
  if (signal != 0) return 128 + signal;
  if (stopped) return 128 + SIGTERM;
  return failed > 0 || missing > 0 ? kExitSomeFailed : kExitOk;
}

// ---------------------------------------------------------------------------------------------
// The work list

namespace {

/// Split one manifest line into cells ("..." quoting with "" for a quote).
std::vector<std::string> split_csv(std::string_view line) {
  std::vector<std::string> cells;
  std::string cell;
  bool quoted = false, was_quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"') {
        if (i + 1 < line.size() && line[i + 1] == '"') {
          cell += '"';
          ++i;
        } else {
          quoted = false;
        }
      } else {
        cell += c;
      }
    } else if (c == '"' && trim(cell).empty()) {
      quoted = was_quoted = true;
      cell.clear();
    } else if (c == ',') {
      cells.push_back(was_quoted ? cell : std::string(trim(cell)));
      cell.clear();
      was_quoted = false;
    } else {
      cell += c;
    }
  }
  cells.push_back(was_quoted ? cell : std::string(trim(cell)));
  return cells;
}

/// The first line that is neither blank nor a comment, or nullopt.
std::optional<std::string> first_content_line(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::string line;
  for (int n = 0; n < 1000 && std::getline(in, line); ++n) {
    const std::string_view t = trim(line);
    if (t.empty() || t.front() == '#') continue;
    return std::string(t);
  }
  return std::nullopt;
}

bool is_manifest(const fs::path& file) {
  const auto line = first_content_line(file);
  if (!line) return false;
  const auto cells = split_csv(*line);
  return !cells.empty() && cells.front() == "path";
}

std::string normal(const fs::path& p) {
  std::string s = p.lexically_normal().generic_string();
  if (s.size() > 1 && s.back() == '/') s.pop_back();
  return s.empty() ? std::string(".") : s;
}

void read_manifest(const fs::path& manifest, std::vector<BatchFlight>& out) {
  const std::string name = manifest.string();
  std::ifstream in(manifest, std::ios::binary);
  if (!in) throw InputError(name, 0, 0, "cannot open the manifest");
  const fs::path dir = manifest.parent_path();
  std::string raw;
  int line_no = 0;
  int col_path = -1, col_rocket = -1, col_flight = -1;
  std::size_t columns = 0;
  while (std::getline(in, raw)) {
    ++line_no;
    const std::string_view t = trim(raw);
    if (t.empty() || t.front() == '#') continue;
    const std::vector<std::string> cells = split_csv(t);
    if (col_path < 0) {
      columns = cells.size();
      for (std::size_t c = 0; c < cells.size(); ++c) {
        const int ci = static_cast<int>(c);
        int* slot = cells[c] == "path" ? &col_path : cells[c] == "rocket" ? &col_rocket : cells[c] == "flight" ? &col_flight : nullptr;
        if (slot == nullptr) {
          throw InputError(name, line_no, 1, fmt::format("unknown manifest column '{}' (columns: path,rocket[,flight])", cells[c]));
        }
        if (*slot >= 0) throw InputError(name, line_no, 1, fmt::format("manifest column '{}' given twice", cells[c]));
        *slot = ci;
      }
      if (col_path != 0) throw InputError(name, line_no, 1, "the manifest header must start with 'path'");
      continue;
    }
    if (cells.size() > columns) {
      throw InputError(name, line_no, 1, fmt::format("{} cells, the header has {}", cells.size(), columns));
    }
    auto cell = [&](int c) { return c >= 0 && static_cast<std::size_t>(c) < cells.size() ? cells[static_cast<std::size_t>(c)] : std::string(); };
    const std::string path = cell(col_path);
    if (path.empty()) throw InputError(name, line_no, 1, "empty path");
    BatchFlight f;
    const fs::path p(path);
    f.path = normal(p.is_absolute() ? p : dir / p);
    f.rel = normal(p);
    const std::string rocket = cell(col_rocket);
    if (!rocket.empty()) {
      const fs::path r(rocket);
      f.rocket = is_preset(rocket) || r.is_absolute() ? rocket : normal(dir / r);
    }
    f.flight = cell(col_flight);
    out.push_back(std::move(f));
  }
  if (col_path < 0) throw InputError(name, 0, 0, "empty manifest (no 'path,rocket[,flight]' header)");
}

void walk_folder(const fs::path& root, const std::string& root_text, std::vector<BatchFlight>& out) {
  std::error_code ec;
  fs::recursive_directory_iterator it(root, fs::directory_options::skip_permission_denied, ec), end;
  if (ec) throw std::invalid_argument(fmt::format("{}: cannot list the folder: {}", root_text, ec.message()));
  for (; it != end; it.increment(ec)) {
    if (ec) throw std::invalid_argument(fmt::format("{}: cannot list the folder: {}", root_text, ec.message()));
    const fs::path& p = it->path();
    const std::string leaf = p.filename().string();
    if (!leaf.empty() && leaf.front() == '.') {  // hidden files and folders (.git, temporaries)
      if (it->is_directory(ec)) it.disable_recursion_pending();
      continue;
    }
    if (it->is_directory(ec)) {
      // An output folder of a batch inside the archive is not input.
      if (fs::exists(p / kResultsName, ec) || fs::exists(p / kJournalName, ec) || fs::exists(p / kShardFileName, ec)) {
        it.disable_recursion_pending();
      }
      continue;
    }
    if (!it->is_regular_file(ec) || !iequals_ext(p, ".csv")) continue;
    BatchFlight f;
    f.rel = normal(p.lexically_relative(root));
    f.path = normal(fs::path(root_text) / f.rel);
    out.push_back(std::move(f));
  }
}

}  // namespace

std::vector<BatchFlight> collect_flights(const std::vector<std::string>& inputs) {
  std::vector<BatchFlight> all;
  for (const std::string& input : inputs) {
    std::error_code ec;
    const fs::path p(input);
    const auto st = fs::status(p, ec);
    if (ec || !fs::exists(st)) throw std::invalid_argument(fmt::format("{}: no such file or folder", input));
    if (fs::is_directory(st)) {
      walk_folder(p, input, all);
    } else if (is_manifest(p)) {
      read_manifest(p, all);
    } else {
      BatchFlight f;
      f.path = normal(p);
      f.rel = f.path;
      all.push_back(std::move(f));
    }
  }
  std::stable_sort(all.begin(), all.end(), [](const BatchFlight& a, const BatchFlight& b) { return a.path < b.path; });
  std::vector<BatchFlight> unique;
  unique.reserve(all.size());
  for (BatchFlight& f : all) {
    if (!unique.empty() && unique.back().path == f.path) {
      BatchFlight& u = unique.back();
      if (u.rocket != f.rocket) {
        throw std::invalid_argument(
            fmt::format("{}: listed twice with different rockets ('{}' and '{}')", f.path, u.rocket, f.rocket));
      }
      if (u.flight.empty()) u.flight = f.flight;
      continue;
    }
    unique.push_back(std::move(f));
  }
  return unique;
}

// ---------------------------------------------------------------------------------------------
// Summary CSV

std::string summary_header() {
  std::string h = "path,flight,status,hash,rocket,pitch_samples,yaw_samples";
  for (int j = 0; j < kNumParams; ++j) {
    h += ',';
    h += param_key(j);
    h += ',';
    h += param_sigma_key(j);
  }
  h += ",mallaunch_rate_mrad_s,mallaunch_rate_sigma_mrad_s,exceeds_goal,misalignment_rate_mrad_s,"
       "pitch_rms_mrad,yaw_rms_mrad,whiteness_p,sigma_basis,warnings,effects_found,error";
  return h;
}

std::string summary_row(const ojson& r) {
  const auto str = [&](const char* key) {
    const auto it = r.find(key);
    return it != r.end() && it->is_string() ? it->get<std::string>() : std::string();
  };
  const auto add = [](std::string& out, const std::string& cell) {
    out += ',';
    out += cell;
  };
  std::string row = csv_cell(str("path"));
  add(row, csv_cell(str("flight")));
  add(row, csv_cell(str("status")));
  add(row, csv_cell(str("hash")));
  add(row, csv_cell(str("rocket")));
  const ojson* rep = at(r, {"report"});
  const bool have = rep != nullptr && rep->is_object();
  const ojson kNull;
  const ojson& report = have ? *rep : kNull;
  add(row, num_cell(at(report, {"input", "pitch_samples"})));
  add(row, num_cell(at(report, {"input", "yaw_samples"})));
  for (int j = 0; j < kNumParams; ++j) {
    const std::string key = param_key(j);
    add(row, num_cell(at(report, {"estimates", key.c_str(), "value"})));
    add(row, num_cell(at(report, {"estimates", key.c_str(), "sigma"})));
  }
  add(row, num_cell(at(report, {"mallaunch", "rate_mrad_s", "value"})));
  add(row, num_cell(at(report, {"mallaunch", "rate_mrad_s", "sigma"})));
  const ojson* exceeds = at(report, {"mallaunch", "exceeds_goal"});
  row += ",";
  if (exceeds != nullptr && exceeds->is_boolean()) row += exceeds->get<bool>() ? "true" : "false";
  add(row, num_cell(at(report, {"mallaunch", "misalignment_rate_mrad_s", "value"})));
  add(row, num_cell(at(report, {"residuals", "pitch_rms_mrad"})));
  add(row, num_cell(at(report, {"residuals", "yaw_rms_mrad"})));
  add(row, num_cell(at(report, {"residuals", "ljung_box", "p_value"})));
  const ojson* basis = at(report, {"sigma_basis"});
  add(row, csv_cell(basis != nullptr && basis->is_string() ? basis->get<std::string>() : std::string()));
  const ojson* warnings = at(report, {"warnings"});
  row += ",";
  if (warnings != nullptr && warnings->is_array()) row += std::to_string(warnings->size());
  row += ",";
  if (const ojson* d = at(r, {"diagnose", "effects_found"}); d != nullptr && d->is_array()) {
    std::string names;
    for (const auto& e : *d) {
      if (!names.empty()) names += ';';
      names += e.is_string() ? e.get<std::string>() : e.dump();
    }
    row += csv_cell(names.empty() ? "none" : names);
  }
  add(row, csv_cell(str("error")));
  return row;
}

// ---------------------------------------------------------------------------------------------
// Batch

BatchStats run_batch(const BatchOptions& opt, std::ostream& err) {
  const auto t0 = std::chrono::steady_clock::now();
  if (opt.outdir.empty()) throw std::invalid_argument("no output folder (-o OUTDIR)");
  if (opt.inputs.empty()) throw std::invalid_argument("no INPUT (a folder of lever-csv files or a manifest CSV)");
  if (opt.jobs < 0) throw std::invalid_argument(fmt::format("--jobs: must be >= 0 (got {})", opt.jobs));
  if (opt.shard.count < 1 || opt.shard.index < 1 || opt.shard.index > opt.shard.count) {
    throw std::invalid_argument(fmt::format("--shard: {}/{} is not I/N with 1 <= I <= N", opt.shard.index, opt.shard.count));
  }
  check_summary_plot_name(opt.summary_plot);

  // 1. The work list.
  std::vector<BatchFlight> flights = collect_flights(opt.inputs);
  if (flights.empty()) {
    throw std::invalid_argument(fmt::format("no flights: no *.csv file in {}", fmt::join(opt.inputs, ", ")));
  }
  ShardRecord record;
  record.shard = opt.shard;
  record.diagnose = opt.diagnose;
  record.rocket = opt.rocket;
  record.archive.reserve(flights.size());
  for (const BatchFlight& f : flights) record.archive.push_back(f.rel);
  std::sort(record.archive.begin(), record.archive.end());
  if (opt.shard.count > 1) {
    std::erase_if(flights, [&](const BatchFlight& f) { return shard_of(f.rel, opt.shard.count) != opt.shard.index; });
  }
  const std::size_t n = flights.size();

  prepare_outdir(opt.outdir);
  const Fd lock = lock_outdir(opt.outdir);
  begin_shard(opt.outdir, record);
  const fs::path journal_path = opt.outdir / kJournalName;
  const fs::path results_path = opt.outdir / kResultsName;

  // 2. Previous results (sources: 0 = results.jsonl, 1 = journal.jsonl).
  struct Prev {
    Loc loc;
    std::uint64_t hash = 0, settings = 0;
    bool has_hashes = false;
    bool ok = false;
  };
  std::vector<Prev> prev(opt.resume ? n : 0);
  Fd results_fd;
  Fd journal_fd;
  std::uint64_t journal_end = 0;
  const auto index_of = [&](const std::string& path) -> std::optional<std::size_t> {
    const auto it = std::lower_bound(flights.begin(), flights.end(), path,
                                     [](const BatchFlight& f, const std::string& p) { return f.path < p; });
    if (it == flights.end() || it->path != path) return std::nullopt;
    return static_cast<std::size_t>(it - flights.begin());
  };
  const auto index_source = [&](int fd, int src) {
    std::optional<std::size_t> last;  // the flight of the previous line, if it was a result
    return scan_lines(fd, [&](std::string_view line, std::uint64_t off) {
      if (!line.empty() && line.front() == '#') {
        // A summary row right after its result line.
        if (last && prev[*last].loc.src == src && prev[*last].loc.off + prev[*last].loc.len + 1 == off) {
          prev[*last].loc.row_len = static_cast<std::uint32_t>(line.size() - 1);
        }
        last.reset();
        return;
      }
      last.reset();
      const auto keys = line_keys(line);
      if (!keys) return;
      const auto i = index_of(keys->path);
      if (!i) return;
      last = i;
      Prev& p = prev[*i];
      p.loc = Loc{src, off, static_cast<std::uint32_t>(line.size()), 0};
      p.ok = keys->ok;
      p.has_hashes = keys->hash && keys->settings;
      p.hash = keys->hash.value_or(0);
      p.settings = keys->settings.value_or(0);
    });
  };
  if (opt.resume) {
    results_fd = Fd(::open(results_path.c_str(), O_RDONLY | O_CLOEXEC));
    if (results_fd) (void)index_source(results_fd.get(), 0);
    journal_fd = Fd(::open(journal_path.c_str(), O_RDWR | O_CREAT | O_APPEND | O_CLOEXEC, 0644));
    if (!journal_fd) throw std::runtime_error(fmt::format("{}: cannot open: {}", journal_path.string(), errno_text()));
    journal_end = index_source(journal_fd.get(), 1);
    // Cut a torn last line (a run killed while writing) so that new lines start clean.
    if (::ftruncate(journal_fd.get(), static_cast<off_t>(journal_end)) != 0) {
      throw std::runtime_error(fmt::format("{}: cannot truncate: {}", journal_path.string(), errno_text()));
    }
  } else {
    journal_fd = Fd(::open(journal_path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644));
    if (!journal_fd) throw std::runtime_error(fmt::format("{}: cannot open: {}", journal_path.string(), errno_text()));
  }

  // 3. The flights, in parallel.
  const int jobs = concurrency(opt.jobs);
  tbb::task_arena arena(jobs);
  SignalGuard signals(opt.handle_signals);
  const auto stop_requested = [&] {
    return g_stop_signal.load() != 0 || (opt.stop != nullptr && opt.stop->load());
  };

  struct Finished {
    std::size_t index;
    std::string line;  // empty: reuse the previous line
    std::string row;
  };
  std::mutex mutex;
  std::condition_variable wake;
  std::vector<Finished> pending;
  std::vector<std::string> messages;
  std::atomic<std::size_t> done{0}, processed{0}, failed{0}, reused{0}, ok_count{0};
  std::atomic<bool> finished{false};
  std::exception_ptr worker_failure;
  RocketFingerprints fingerprints;

  const auto work = [&](std::size_t i) {
    const BatchFlight& f = flights[i];
    const std::optional<std::string> bytes = read_file(f.path);
    const std::string rocket_arg = !opt.rocket.empty() ? opt.rocket : f.rocket;
    std::string rocket_ref = rocket_arg;
    fs::path base;
    if (rocket_ref.empty() && bytes) {
      rocket_ref = header_rocket(*bytes);
      base = fs::path(f.path).parent_path();
    }
    std::uint64_t settings = fnv1a64(kBatchSchema);
    settings = fnv1a64(opt.diagnose ? "|diagnose" : "|fit", settings);
    settings = fnv1a64("|rocket:" + rocket_arg + "|", settings);
    settings = fnv1a64(hash_string(fingerprints.get(rocket_ref, base)), settings);
    if (opt.resume && bytes) {
      const Prev& p = prev[i];
      if (p.loc.valid() && (p.ok || !opt.retry_failed) && p.has_hashes && p.hash == fnv1a64(*bytes) &&
          p.settings == settings) {
        {
          const std::lock_guard<std::mutex> lk(mutex);
          pending.push_back({i, std::string(), std::string()});
        }
        ++reused;
        (p.ok ? ok_count : failed)++;
        ++done;
        return;
      }
    }
    FlightOutcome o;
    try {
      o = process_flight(f, bytes, settings, rocket_arg, rocket_ref, opt.diagnose);
    } catch (const std::exception& e) {
      // Fault isolation: whatever happens to one flight is that flight's error.
      std::string what = e.what();
      std::replace(what.begin(), what.end(), '\n', ' ');
      o = finish_outcome(result_head(f, f.flight, bytes, settings, rocket_ref, kExitFit,
                                     fmt::format("{}: internal error: {}", f.path, what)),
                         "null", nullptr, nullptr);
    }
    {
      const std::lock_guard<std::mutex> lk(mutex);
      pending.push_back({i, std::move(o.line), std::move(o.row)});
      if (!o.ok) messages.push_back(std::move(o.error));
    }
    (o.ok ? ok_count : failed)++;
    ++processed;
    ++done;
  };

  std::thread driver([&] {
    try {
      arena.execute([&] {
        tbb::parallel_for(
            tbb::blocked_range<std::size_t>(0, n, 1),
            [&](const tbb::blocked_range<std::size_t>& r) {
              for (std::size_t i = r.begin(); i != r.end(); ++i) {
                if (stop_requested()) return;
                work(i);
              }
            },
            tbb::simple_partitioner());
      });
    } catch (...) {
      worker_failure = std::current_exception();
    }
    {
      const std::lock_guard<std::mutex> lk(mutex);
      finished = true;
    }
    wake.notify_all();
  });

  std::vector<Loc> loc(n);
  std::vector<std::uint8_t> examined(n, 0);
  Progress progress(err, progress_style(opt.progress, err), n, "lever-fit batch", opt.progress_interval_s);
  std::size_t errors_printed = 0;
  auto last_sync = std::chrono::steady_clock::now();
  std::string buffer;
  std::exception_ptr main_failure;
  const auto flush = [&](bool sync) {
    std::vector<Finished> batch;
    std::vector<std::string> msgs;
    {
      const std::lock_guard<std::mutex> lk(mutex);
      batch.swap(pending);
      msgs.swap(messages);
    }
    buffer.clear();
    for (Finished& fin : batch) {
      examined[fin.index] = 1;
      if (fin.line.empty()) {
        loc[fin.index] = prev[fin.index].loc;
      } else {
        loc[fin.index] = Loc{1, journal_end + buffer.size(), static_cast<std::uint32_t>(fin.line.size()),
                             static_cast<std::uint32_t>(fin.row.size())};
        buffer += fin.line;
        buffer += "\n#";
        buffer += fin.row;
        buffer += '\n';
      }
    }
    if (!buffer.empty()) {
      write_all(journal_fd.get(), buffer, journal_path);
      journal_end += buffer.size();
    }
    const auto now = std::chrono::steady_clock::now();
    if (sync || now - last_sync > std::chrono::seconds(1)) {
      (void)::fdatasync(journal_fd.get());
      last_sync = now;
    }
    for (const std::string& m : msgs) {
      if (errors_printed < kMaxPrintedErrors) {
        progress.message(fmt::format("{}: {}", kProgramName, m));
      } else if (errors_printed == kMaxPrintedErrors) {
        progress.message(fmt::format("{}: more flights failed; their errors are in {}", kProgramName,
                                     (opt.outdir / kSummaryName).string()));
      }
      ++errors_printed;
    }
  };
  try {
    for (;;) {
      {
        std::unique_lock<std::mutex> lk(mutex);
        wake.wait_for(lk, std::chrono::milliseconds(100), [&] { return finished.load(); });
      }
      const bool last = finished.load();
      flush(last);
      progress.update(done.load(), processed.load(), failed.load());
      if (last) break;
    }
  } catch (...) {
    main_failure = std::current_exception();
    g_stop_signal.store(SIGTERM);  // stop the workers: the journal cannot be written
  }
  driver.join();
  progress.finish();
  if (main_failure) std::rethrow_exception(main_failure);
  if (worker_failure) std::rethrow_exception(worker_failure);
  const int sig = g_stop_signal.load();
  const bool stopped = sig != 0 || (opt.stop != nullptr && opt.stop->load());

  // 4. The final files, in path order: this run's results, reused ones, and (after a stop)
  // the previous results of the flights not reached.
  std::vector<Loc> order;
  order.reserve(n);
  std::size_t not_done = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (examined[i]) {
      order.push_back(loc[i]);
    } else {
      ++not_done;
      if (opt.resume && prev[i].loc.valid()) order.push_back(prev[i].loc);
    }
  }
  const std::vector<int> fds = {results_fd ? results_fd.get() : -1, journal_fd.get()};
  const RebuildTotals totals = rebuild(order, fds, opt.outdir, arena);
  journal_fd.reset();
  results_fd.reset();
  ::unlink(journal_path.c_str());
  fsync_dir(opt.outdir);

  BatchStats stats;
  stats.total = n;
  stats.fitted = processed.load();
  stats.reused = reused.load();
  stats.failed = failed.load();
  stats.ok = ok_count.load();
  stats.not_done = not_done;
  stats.stopped = stopped;
  stats.signal = sig;
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  std::string shard = opt.shard.count > 1 ? fmt::format(" (shard {}/{})", opt.shard.index, opt.shard.count) : "";
  if (stopped) {
    err << fmt::format(
        "{} batch: stopped by {}{}: {} of {} flights done ({} ok, {} failed; {} fitted, {} reused) in {:.1f} s; {} "
        "has {} results; finish with --resume\n",
        kProgramName, sig != 0 ? signal_name(sig) : "request", shard, stats.ok + stats.failed, n, stats.ok,
        stats.failed, stats.fitted, stats.reused, stats.seconds, results_path.string(), totals.ok + totals.failed);
  } else {
    finish_shard(opt.outdir, DoneRecord{opt.shard, record.archive_id(), totals.ok + totals.failed, totals.ok,
                                        totals.failed, totals.results_hash});
    maybe_plot(opt.summary_plot, totals,
               fmt::format("{} flights{} ({} failed)", totals.ok + totals.failed, shard, totals.failed));
    err << fmt::format("{} batch: {} flights{}: {} ok, {} failed; {} fitted, {} reused; {:.1f} s, {}; results in {}\n",
                       kProgramName, n, shard, stats.ok, stats.failed, stats.fitted, stats.reused, stats.seconds,
                       rate_text(static_cast<double>(stats.fitted), stats.seconds), results_path.string());
  }
  err.flush();
  return stats;
}

// ---------------------------------------------------------------------------------------------
// Merge

namespace {

/// One result line of a shard folder, by the flight's identity (rel + content hash).
struct MergeEntry {
  std::string path, rel;
  std::optional<std::uint64_t> hash;
  std::size_t folder = 0;
  Loc loc;
};

/// The result lines of a shard folder and whether they are its whole shard.
struct FolderResults {
  std::vector<MergeEntry> entries;
  Fd fd;
  bool finished = false;
  std::string why_not;  ///< when not finished
};

FolderResults read_folder_results(const ShardFolder& f, std::size_t folder) {
  const fs::path file = f.dir / kResultsName;
  const ShardSpec& shard = f.record.shard;
  FolderResults r;
  r.fd = Fd(::open(file.c_str(), O_RDONLY | O_CLOEXEC));
  if (!r.fd) {
    if (f.done) throw InputError(file.string(), 0, 0, fmt::format("cannot open: {}", errno_text()));
    r.why_not = fmt::format("no {} and no {}", kResultsName, kDoneFileName);
    return r;
  }
  std::uint64_t hash = kFnvOffset;
  int line_no = 0;
  const std::uint64_t complete = scan_lines(r.fd.get(), [&](std::string_view line, std::uint64_t off) {
    ++line_no;
    hash = fnv1a64("\n", fnv1a64(line, hash));
    auto keys = line_keys(line);
    if (!keys) throw InputError(file.string(), line_no, 0, "not a lever-fit batch result line");
    if (shard_of(keys->rel, shard.count) != shard.index) {
      throw InputError(file.string(), line_no, 0,
                       fmt::format("{} belongs to shard {}/{}, not to this folder's {}/{}", keys->rel,
                                   shard_of(keys->rel, shard.count), shard.count, shard.index, shard.count));
    }
    r.entries.push_back({std::move(keys->path), std::move(keys->rel), keys->hash, folder,
                         Loc{static_cast<int>(folder), off, static_cast<std::uint32_t>(line.size())}});
  });
  struct stat st {};
  const bool torn = ::fstat(r.fd.get(), &st) != 0 || static_cast<std::uint64_t>(st.st_size) != complete;
  if (!f.done) {
    r.why_not = fmt::format("no {}: stopped, killed or still running", kDoneFileName);
  } else if (torn || f.done->shard.index != shard.index || f.done->shard.count != shard.count ||
             f.done->archive_id != f.record.archive_id() || f.done->results_hash != hash ||
             f.done->flights != r.entries.size()) {
    r.why_not = fmt::format("its {} does not match its {} and {}", kDoneFileName, kShardFileName, kResultsName);
  } else {
    r.finished = true;
  }
  return r;
}

/// A flight in two folders means overlapping shards: refused, whatever the results say.
void check_each_flight_once(std::vector<MergeEntry>& entries, const std::vector<ShardFolder>& folders) {
  std::sort(entries.begin(), entries.end(), [](const MergeEntry& a, const MergeEntry& b) {
    return std::tie(a.rel, a.hash, a.folder) < std::tie(b.rel, b.hash, b.folder);
  });
  for (std::size_t i = 1; i < entries.size(); ++i) {
    const MergeEntry& a = entries[i - 1];
    const MergeEntry& b = entries[i];
    if (a.rel == b.rel && a.hash == b.hash && a.folder != b.folder) {
      throw InputError(a.rel, 0, 0,
                       fmt::format("the same flight ({}) is in {} and in {}", a.hash ? hash_string(*a.hash) : "unread",
                                   folders[a.folder].dir.string(), folders[b.folder].dir.string()));
    }
  }
  std::sort(entries.begin(), entries.end(), [](const MergeEntry& a, const MergeEntry& b) { return a.path < b.path; });
  for (std::size_t i = 1; i < entries.size(); ++i) {
    if (entries[i].path == entries[i - 1].path) {
      throw InputError(entries[i].path, 0, 0,
                       fmt::format("in {} and in {}", folders[entries[i - 1].folder].dir.string(),
                                   folders[entries[i].folder].dir.string()));
    }
  }
}

/// The flights of the archive that no finished shard vouches for and no result line holds,
/// sorted, each with its shard.
std::vector<std::pair<std::string, int>> missing_flights(const ShardRecord& whole, const std::vector<MergeEntry>& entries,
                                                         const std::vector<bool>& shard_complete) {
  std::map<std::string, int> present;
  for (const MergeEntry& e : entries) ++present[e.rel];
  std::vector<std::pair<std::string, int>> missing;
  for (const std::string& rel : whole.archive) {
    const int shard = shard_of(rel, whole.shard.count);
    if (shard_complete[static_cast<std::size_t>(shard)]) continue;
    if (auto it = present.find(rel); it != present.end() && it->second > 0) {
      --it->second;
      continue;
    }
    missing.emplace_back(rel, shard);
  }
  return missing;
}

}  // namespace

BatchStats run_merge(const MergeOptions& opt, std::ostream& err) {
  const auto t0 = std::chrono::steady_clock::now();
  if (opt.dirs.empty()) throw std::invalid_argument("no OUTDIR to merge");
  if (opt.outdir.empty()) throw std::invalid_argument("no output folder (-o OUT)");
  check_summary_plot_name(opt.summary_plot);
  std::vector<ShardFolder> folders;
  for (const fs::path& dir : opt.dirs) folders.push_back(read_shard_folder(dir));
  check_same_job(folders);
  const int count = folders.front().record.shard.count;
  std::vector<FolderResults> results;
  std::vector<bool> shard_complete(static_cast<std::size_t>(count) + 1, false);
  for (std::size_t d = 0; d < folders.size(); ++d) {
    results.push_back(read_folder_results(folders[d], d));
    const ShardSpec& s = folders[d].record.shard;
    if (!results.back().finished && !opt.allow_partial) {
      throw InputError(folders[d].dir.string(), 0, 0,
                       fmt::format("shard {}/{} did not finish ({}); finish it with `lever-fit batch ... --shard {}/{} "
                                   "--resume`, or merge with --allow-partial",
                                   s.index, s.count, results.back().why_not, s.index, s.count));
    }
    shard_complete[static_cast<std::size_t>(s.index)] = results.back().finished;
    if (!results.back().finished) {
      err << fmt::format("{} merge: warning: {}: shard {}/{} did not finish ({}); merged as it is\n", kProgramName,
                         folders[d].dir.string(), s.index, s.count, results.back().why_not);
    }
  }
  if (const std::vector<int> absent = missing_shards(folders); !absent.empty() && !opt.allow_partial) {
    throw InputError(fmt::format("shard {}/{}", absent.front(), count), 0, 0,
                     fmt::format("missing: none of the {} folders given holds it ({} of {} shards missing); merge "
                                 "with --allow-partial to go without",
                                 folders.size(), absent.size(), count));
  }
  std::vector<MergeEntry> entries;
  for (FolderResults& r : results) std::move(r.entries.begin(), r.entries.end(), std::back_inserter(entries));
  check_each_flight_once(entries, folders);
  const auto missing = missing_flights(folders.front().record, entries, shard_complete);
  std::vector<Loc> order;
  order.reserve(entries.size());
  for (const MergeEntry& e : entries) order.push_back(e.loc);
  entries = {};

  prepare_outdir(opt.outdir);
  const Fd lock = lock_outdir(opt.outdir);
  ShardRecord whole = folders.front().record;
  whole.shard = ShardSpec{1, 1};
  begin_shard(opt.outdir, whole);
  std::vector<int> raw;
  for (const FolderResults& r : results) raw.push_back(r.fd ? r.fd.get() : -1);
  tbb::task_arena arena(concurrency(0));
  const RebuildTotals totals = rebuild(order, raw, opt.outdir, arena);
  if (missing.empty()) {
    finish_shard(opt.outdir, DoneRecord{whole.shard, whole.archive_id(), order.size(), totals.ok, totals.failed,
                                        totals.results_hash});
  }
  for (const auto& [rel, shard] : missing) err << fmt::format("{} merge: missing {} (shard {}/{})\n", kProgramName, rel, shard, count);
  maybe_plot(opt.summary_plot, totals, fmt::format("{} flights ({} failed)", totals.ok + totals.failed, totals.failed));

  BatchStats stats;
  stats.total = order.size();
  stats.ok = totals.ok;
  stats.failed = totals.failed;
  stats.missing = missing.size();
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  err << fmt::format("{} merge: {} flights from {} folders: {} ok, {} failed{}; results in {}\n", kProgramName,
                     stats.total, folders.size(), stats.ok, stats.failed,
                     missing.empty() ? std::string() : fmt::format("; {} flights missing (listed above)", missing.size()),
                     (opt.outdir / kResultsName).string());
  err.flush();
  return stats;
}

// ---------------------------------------------------------------------------------------------
// Histogram of mallaunch rates

void write_mallaunch_histogram(const fs::path& file, const std::vector<double>& rates_in, double goal,
                               const std::string& title) {
  check_summary_plot_name(file);
  std::vector<double> rates = rates_in;
  std::sort(rates.begin(), rates.end());
  const std::size_t n = rates.size();
  if (!(goal > 0.0)) goal = 10.0;
  const auto quantile = [&](double q) {
    if (n == 0) return std::nan("");
    const double pos = q * static_cast<double>(n - 1);
    const auto lo = static_cast<std::size_t>(std::floor(pos));
    const std::size_t hi = std::min(lo + 1, n - 1);
    return rates[lo] + (pos - static_cast<double>(lo)) * (rates[hi] - rates[lo]);
  };
  const std::size_t above = static_cast<std::size_t>(rates.end() - std::upper_bound(rates.begin(), rates.end(), goal));
  const double max_rate = n > 0 ? rates.back() : 0.0;
  // Bins with an edge on the goal, about sqrt(n) of them (10..60) over 0..xmax.
  const double xmax_wanted = std::max(1.6 * goal, 1.08 * max_rate);
  const int bins_wanted = std::clamp(static_cast<int>(std::sqrt(static_cast<double>(std::max<std::size_t>(n, 1)))) * 2, 12, 60);
  const int per_goal = std::max(1, static_cast<int>(std::round(goal / (xmax_wanted / bins_wanted))));
  const double width = goal / per_goal;
  const int bins = std::max(1, static_cast<int>(std::ceil(xmax_wanted / width)));
  const double xmax = bins * width;
  std::vector<double> counts(static_cast<std::size_t>(bins), 0.0);
  for (double r : rates) {
    const int b = std::clamp(static_cast<int>(std::floor(r / width)), 0, bins - 1);
    counts[static_cast<std::size_t>(b)] += 1.0;
  }
  const double ymax = std::max(1.0, *std::max_element(counts.begin(), counts.end())) * 1.18;

  const std::string stats_line =
      n > 0 ? fmt::format("{} fitted flights: median {:.2f} mrad/s, 90th percentile {:.2f}, max {:.2f}; {} above the goal ({:.1f}%)",
                          n, quantile(0.5), quantile(0.9), max_rate, above, 100.0 * static_cast<double>(above) / static_cast<double>(n))
            : std::string("no fitted flights");
  const std::string legend = "bars: blue at or below the goal, red above it";

  static constexpr std::array<PlotColour, 6> kPalette = {
      {{255, 255, 255}, {40, 40, 40}, {45, 110, 180}, {205, 60, 50}, {215, 215, 215}, {120, 120, 120}}};
  PlotSession session(file, 1400, 860, kPalette);
  const PlplotApi& pl = session.pl();
  pl.plfont(1);
  pl.plschr(0.0, 0.8);
  pl.plvpor(0.09, 0.97, 0.12, 0.84);
  pl.plwind(0.0, xmax, 0.0, ymax);
  pl.plcol0(4);
  pl.plwidth(0.6);
  pl.plbox("g", 0.0, 0, "g", 0.0, 0);
  for (int k = 0; k < bins; ++k) {
    const double c = counts[static_cast<std::size_t>(k)];
    if (c <= 0.0) continue;
    PLFLT x[4] = {k * width, (k + 1) * width, (k + 1) * width, k * width};
    PLFLT y[4] = {0.0, 0.0, c, c};
    pl.plcol0((k + 0.5) * width > goal ? 3 : 2);
    pl.plfill(4, x, y);
    pl.plcol0(1);
    pl.plwidth(0.5);
    pl.plline(4, x, y);
  }
  pl.plcol0(1);
  pl.plwidth(1.0);
  pl.plbox("bcnst", 0.0, 0, "bcnstv", 0.0, 0);
  // The goal.
  PLFLT gx[2] = {goal, goal};
  PLFLT gy[2] = {0.0, ymax};
  pl.plcol0(3);
  pl.plwidth(2.5);
  pl.pllsty(2);
  pl.plline(2, gx, gy);
  pl.pllsty(1);
  pl.plwidth(1.0);
  pl.plschr(0.0, 0.7);
  pl.plptex(goal + 0.01 * xmax, 0.94 * ymax, 1.0, 0.0, 0.0, fmt::format("goal {:g} mrad/s", goal).c_str());
  pl.plcol0(1);
  pl.plschr(0.0, 0.8);
  pl.pllab("vibration-induced mallaunch rate |#gw′| = C |(d#gH#dn0#u/dt, d#gQ#dn0#u/dt)|  (mrad/s)", "flights", "");
  pl.plschr(0.0, 1.0);
  pl.plmtex("t", 3.2, 0.5, 0.5, fmt::format("Mallaunch rates of a batch — {}", title).c_str());
  pl.plschr(0.0, 0.7);
  pl.plmtex("t", 1.4, 0.5, 0.5, stats_line.c_str());
  pl.plschr(0.0, 0.65);
  pl.plcol0(1);
  pl.plptex(0.99 * xmax, 0.94 * ymax, 1.0, 0.0, 1.0, legend.c_str());
  session.finish();
}

}  // namespace lever
