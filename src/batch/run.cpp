// A batch run (batch.hpp; design and file formats in docs/batch.md), in its jobs:
//   1. the work list: INPUTs expanded, sorted by path, cut to the shard (shard_work);
//   2. with --resume, the complete lines of OUTDIR/results.jsonl and OUTDIR/journal.jsonl
//      indexed by flight (open_result_files);
//   3. the flights in parallel on a driver thread (parallel_indices; FlightWork::run per flight), each
//      finished line handed to the main thread (Handoff), which appends the lines to the journal
//      and their rows to the row file in path order and draws the progress (JournalWriter);
//   4. the final files: a fresh run that wrote every flight in path order renames the journal and
//      the row file into place; any other run rebuilds them in path order; then the done
//      record and the last line.
// Also the test hook LEVER_TEST_HOLD (TestHold): tests that stop or kill a run midway wait for
// it to hold instead of guessing how long a run takes.
#include "lever/batch/batch.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <cstdlib>
#include <deque>
#include <exception>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <ostream>
#include <stdexcept>
#include <string_view>
#include <thread>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "lever/batch/completeness.hpp"
#include "lever/batch/detail/flight.hpp"
#include "lever/batch/detail/parallel.hpp"
#include "lever/batch/detail/store.hpp"
#include "lever/batch/failure_report.hpp"
#include "lever/batch/files.hpp"
#include "lever/error_status.hpp"
#include "lever/batch/progress.hpp"
#include "lever/batch/summary.hpp"
#include "lever/io/atomic_file.hpp"
#include "lever/io/rocket_file.hpp"
#include "lever/report/plot_histogram.hpp"
#include "lever/report/plot_session.hpp"

namespace lever {

using namespace detail;

namespace {

constexpr std::size_t kMaxPrintedErrors = 20;
constexpr const char* kProgram = "lever-fit";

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

std::string rate_text(double n, double seconds) {
  return seconds > 0.0 ? fmt::format("{:.0f} flights/s", n / seconds) : std::string("-");
}

// --- The test hook -------------------------------------------------------------------------------

/// LEVER_TEST_HOLD="N:PATH" (docs/batch.md, "Test hook"): the flights 0..N-1 of the work list run;
/// a worker given flight N or later waits, before loading it, until the file PATH exists or the
/// run is stopped (SIGINT, SIGTERM, request); once the first N flights' lines are written to the
/// journal and the row file and fdatasynced, PATH.held is created. So a test that waits for
/// PATH.held finds exactly N flights done, durably, none running, and the run still going, on a
/// machine of any speed. With N at or above the number of flights it does nothing. A relative PATH is taken in OUTDIR, so that the tasks of a job array
/// that share one environment each have their own. Read once per process; unset, it costs a
/// test of one bool per flight.
struct TestHold {
  bool on = false;
  std::size_t after = 0;
  std::string path;  ///< as given (relative to OUTDIR when not absolute)

  static const TestHold& from_environment() {
    static const TestHold hold = parse(std::getenv("LEVER_TEST_HOLD"));
    return hold;
  }

  static TestHold parse(const char* value) {
    TestHold h;
    if (value == nullptr || *value == '\0') return h;
    const std::string_view v(value);
    const auto colon = v.find(':');
    std::size_t n = 0;
    bool digits = colon != std::string_view::npos && colon > 0 && colon + 1 < v.size();
    for (std::size_t k = 0; digits && k < colon; ++k) {
      digits = v[k] >= '0' && v[k] <= '9' && n < (std::size_t{1} << 40);
      n = n * 10 + static_cast<std::size_t>(v[k] - '0');
    }
    if (!digits) throw UsageError(fmt::format("LEVER_TEST_HOLD: '{}' is not N:PATH (a test hook)", v));
    h.on = true;
    h.after = n;
    h.path = std::string(v.substr(colon + 1));
    return h;
  }
};

/// One run's view of the hook: the paths resolved against OUTDIR.
class Hold {
 public:
  /// Off when the work list has no flight N: a run that cannot hold never says it does.
  Hold(const TestHold& hook, const fs::path& outdir, std::size_t flights)
      : on_(hook.on && hook.after < flights),
        after_(hook.after),
        release_(on_ ? outdir / hook.path : fs::path()),  // an absolute path stays itself
        marker_(on_ ? fs::path(release_.string() + ".held") : fs::path()) {}

  /// Before flight i: false when the run was stopped while holding (the flight is not run).
  bool pass(std::size_t i, const std::function<bool()>& stop_requested) const {
    if (!on_ || i < after_) return true;
    while (!stop_requested()) {
      if (::access(release_.c_str(), F_OK) == 0) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));  // the poll of a test hook
    }
    return false;
  }

  /// On the main thread after each journal write, with the number of flights written so far.
  template <class Sync>
  void written(std::size_t flights, Sync&& sync) {
    if (!on_ || marked_ || flights < after_) return;
    sync();  // the N lines on disk before anyone is told
    const Fd fd(::open(marker_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644));
    if (!fd) throw std::runtime_error(fmt::format("{}: cannot create: {}", marker_.string(), errno_text()));
    marked_ = true;
  }

 private:
  bool on_;
  std::size_t after_;
  fs::path release_, marker_;
  bool marked_ = false;
};

// --- 1. The work list --------------------------------------------------------------------------

void validate(const BatchOptions& opt) {
  if (opt.outdir.empty()) throw UsageError("no output folder (-o OUTDIR)");
  if (opt.inputs.empty()) throw UsageError("no INPUT (a folder of lever-csv files or a manifest CSV)");
  if (opt.jobs < 0) throw UsageError(fmt::format("--jobs: must be >= 0 (got {})", opt.jobs));
  if (opt.shard.count < 1 || opt.shard.index < 1 || opt.shard.index > opt.shard.count) {
    throw UsageError(fmt::format("--shard: {}/{} is not I/N with 1 <= I <= N", opt.shard.index, opt.shard.count));
  }
  if (!opt.summary_plot.empty()) {
    try {
      check_plot_name(opt.summary_plot);
    } catch (const std::invalid_argument& e) {
      throw UsageError(fmt::format("--summary-plot: {}", e.what()));
    }
  }
}

struct ShardWork {
  std::vector<BatchFlight> flights;  ///< this shard's, sorted by path
  ShardRecord record;                ///< the whole archive, for shard.json
};

ShardWork shard_work(const BatchOptions& opt) {
  ShardWork w;
  w.flights = collect_flights(opt.inputs);
  if (w.flights.empty()) {
    throw UsageError(fmt::format("no flights: no *.csv file in {}", fmt::join(opt.inputs, ", ")));
  }
  w.record.shard = opt.shard;
  w.record.diagnose = opt.diagnose;
  w.record.rocket = opt.rocket;
  w.record.archive.reserve(w.flights.size());
  for (const BatchFlight& f : w.flights) w.record.archive.push_back(f.rel);
  std::sort(w.record.archive.begin(), w.record.archive.end());
  if (opt.shard.count > 1) {
    std::erase_if(w.flights, [&](const BatchFlight& f) { return shard_of(f.rel, opt.shard.count) != opt.shard.index; });
  }
  return w;
}

// --- 2. Previous results and the journal -------------------------------------------------------

/// A complete result line of an earlier run for a flight of the work list.
struct Previous {
  Loc loc;
  std::uint64_t hash = 0, settings = 0;
  bool has_hashes = false;
  bool ok = false;
};

/// The sources of the final files (rebuild's fds, in this order).
enum Source : int { kFromResults = 0, kFromJournal = 1, kFromRows = 2 };

/// The open files of the run: results.jsonl (resume only), the journal (result lines) and the
/// row file (the summary header, then a row per journal line, in the same order).
struct ResultFiles {
  Fd results;
  Fd journal;
  Fd rows;
  std::uint64_t journal_end = 0, rows_end = 0;
  std::vector<Previous> prev;  ///< by flight index (resume only)
};

/// Index the complete result lines of one source; returns the end of its last complete line.
std::uint64_t index_source(int fd, int src, const std::vector<BatchFlight>& flights, std::vector<Previous>& prev) {
  const auto index_of = [&](const std::string& path) -> std::optional<std::size_t> {
    const auto it = std::lower_bound(flights.begin(), flights.end(), path,
                                     [](const BatchFlight& f, const std::string& p) { return f.path < p; });
    if (it == flights.end() || it->path != path) return std::nullopt;
    return static_cast<std::size_t>(it - flights.begin());
  };
  std::optional<std::size_t> last;  // the flight of the previous line, if it was a result
  return scan_lines(fd, [&](std::string_view line, std::uint64_t off) {
    if (!line.empty() && line.front() == '#') {
      // A summary row right after its result line (the journal of an older lever-fit).
      if (last && prev[*last].loc.src == src && prev[*last].loc.off + prev[*last].loc.len + 1 == off) {
        prev[*last].loc.row_len = static_cast<std::uint32_t>(line.size() - 1);
        prev[*last].loc.row_src = src;
        prev[*last].loc.row_off = off + 1;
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
    Previous& p = prev[*i];
    p.loc = Loc{src, off, static_cast<std::uint32_t>(line.size()), 0};
    p.ok = keys->ok;
    p.has_hashes = keys->hash && keys->settings;
    p.hash = keys->hash.value_or(0);
    p.settings = keys->settings.value_or(0);
  });
}

ResultFiles open_result_files(const BatchOptions& opt, const std::vector<BatchFlight>& flights) {
  const fs::path journal_path = opt.outdir / kJournalName;
  const fs::path rows_path = opt.outdir / kJournalRowsName;
  const fs::path results_path = opt.outdir / kResultsName;
  ResultFiles files;
  const int truncate = opt.resume ? 0 : O_TRUNC;  // a run without --resume starts afresh
  files.journal = Fd(::open(journal_path.c_str(), O_RDWR | O_CREAT | O_APPEND | O_CLOEXEC | truncate, 0644));
  if (!files.journal) throw UsageError(fmt::format("{}: cannot open: {}", journal_path.string(), errno_text()));
  // Always afresh: the rows of an earlier run have no recorded places (a resumed line without
  // one gets its row from the line).
  files.rows = Fd(::open(rows_path.c_str(), O_RDWR | O_CREAT | O_APPEND | O_CLOEXEC | O_TRUNC, 0644));
  if (!files.rows) throw UsageError(fmt::format("{}: cannot open: {}", rows_path.string(), errno_text()));
  const std::string header = summary_header() + "\n";
  write_all(files.rows.get(), header, rows_path);
  files.rows_end = header.size();
  if (!opt.resume) return files;
  files.prev.resize(flights.size());
  files.results = Fd(::open(results_path.c_str(), O_RDONLY | O_CLOEXEC));
  if (files.results) (void)index_source(files.results.get(), kFromResults, flights, files.prev);
  files.journal_end = index_source(files.journal.get(), kFromJournal, flights, files.prev);
  // Cut a torn last line (a run killed while writing) so that new lines start clean.
  if (::ftruncate(files.journal.get(), static_cast<off_t>(files.journal_end)) != 0) {
    throw std::runtime_error(fmt::format("{}: cannot truncate: {}", journal_path.string(), errno_text()));
  }
  return files;
}

// --- 3. The flights in parallel ---------------------------------------------------------------

/// A finished flight on its way from a worker to the journal.
struct Finished {
  std::size_t index;
  std::string line;  ///< empty: the previous result is reused
  std::string row;
};

/// Workers push; the main thread takes about ten times a second, when kWakeLines are waiting
/// (so that the lines' memory is reused while it is warm) or when all is done.
class Handoff {
 public:
  static constexpr std::size_t kWakeLines = 256;
  void push(Finished f, std::optional<FlightFailure> failure = std::nullopt) {
    bool wake = false;
    {
      const std::lock_guard<std::mutex> lk(mutex_);
      pending_.push_back(std::move(f));
      if (failure) failures_.push_back(std::move(*failure));
      wake = pending_.size() == kWakeLines;
    }
    if (wake) wake_.notify_one();
  }
  void close() {
    {
      const std::lock_guard<std::mutex> lk(mutex_);
      closed_ = true;
    }
    wake_.notify_all();
  }
  /// Waits up to 100 ms; returns true once closed (everything pushed is then taken).
  bool wait_and_take(std::vector<Finished>& lines, std::vector<FlightFailure>& failures) {
    std::unique_lock<std::mutex> lk(mutex_);
    wake_.wait_for(lk, std::chrono::milliseconds(100), [&] { return closed_ || pending_.size() >= kWakeLines; });
    lines.swap(pending_);
    failures.swap(failures_);
    return closed_;
  }

 private:
  std::mutex mutex_;
  std::condition_variable wake_;
  std::vector<Finished> pending_;
  std::vector<FlightFailure> failures_;
  bool closed_ = false;
};

struct Counters {
  std::atomic<std::size_t> done{0}, processed{0}, failed{0}, reused{0}, ok{0};
};

/// What every worker shares: the work list, the earlier results, the rocket cache.
struct FlightWork {
  const BatchOptions& opt;
  const std::vector<BatchFlight>& flights;
  const std::vector<Previous>& prev;
  Handoff& handoff;
  Counters& count;
  const Hold& hold;
  RocketCache rockets;

  /// One flight: read once, reuse an unchanged earlier result, else fit.
  void run(std::size_t i) {
    const BatchFlight& f = flights[i];
    const std::string rocket_arg = !opt.rocket.empty() ? opt.rocket : f.rocket;
    const LoadedFlight in = load_flight(f, rocket_arg);
    const std::string csv_ref = in.record ? in.record->rocket_ref : in.rocket_ref;
    const RocketCache::Entry& rocket = rockets.get(rocket_arg, rocket_arg.empty() ? csv_ref : std::string(), f.path);
    const std::uint64_t settings = settings_hash(opt.diagnose, opt.goal, rocket_arg, rocket);
    if (reusable(i, in, settings)) {
      handoff.push({i, std::string(), std::string()});
      ++count.reused;
      (prev[i].ok ? count.ok : count.failed)++;
      ++count.done;
      return;
    }
    FlightOutcome o;
    try {
      o = process_flight(f, in, rocket, settings, opt.diagnose, opt.goal);
    } catch (const std::exception& e) {
      // Fault isolation: whatever happens to one flight is that flight's error.
      o = internal_error_outcome(f, in, settings, e.what());
    }
    (o.ok ? count.ok : count.failed)++;
    std::optional<FlightFailure> failure;
    if (!o.ok) failure = FlightFailure{i, f.path, std::move(o.error)};
    handoff.push({i, std::move(o.line), std::move(o.row)}, std::move(failure));
    ++count.processed;
    ++count.done;
  }

  bool reusable(std::size_t i, const LoadedFlight& in, std::uint64_t settings) const {
    if (!opt.resume || !in.bytes) return false;  // an unreadable file is always tried again
    const Previous& p = prev[i];
    return p.loc.valid() && (p.ok || !opt.retry_failed) && p.has_hashes && p.hash == fnv1a64(*in.bytes) &&
           p.settings == settings;
  }
};

/// The driver thread: the flights on `jobs` threads (itself and jobs - 1 more), stopping
/// early on a signal or request; closes the handoff when all have returned.
std::thread start_driver(int jobs, FlightWork& work, const std::function<bool()>& stop_requested,
                         std::exception_ptr& failure) {
  return std::thread([jobs, &work, stop_requested, &failure] {
    try {
      parallel_indices(
          work.flights.size(), jobs,
          [&work, &stop_requested](std::size_t i) {
            if (work.opt.before_flight) work.opt.before_flight(i);
            if (work.hold.pass(i, stop_requested)) work.run(i);
          },
          stop_requested);
    } catch (...) {
      failure = std::current_exception();
    }
    work.handoff.close();
  });
}

/// The main thread's side: lines appended to the journal and rows to the row file in path
/// order, in one gathered write each per round, fdatasync about once a second, errors kept for
/// the report at the end (failure_report.hpp), progress drawn. A flight that finishes before one ahead of it
/// waits for it, unless that one takes long (then the waiting are written out of order and the
/// final files are rebuilt instead of renamed).
class JournalWriter {
 public:
  JournalWriter(const BatchOptions& opt, ResultFiles& files, std::size_t n)
      : opt_(opt), files_(files), loc_(n), examined_(n, 0) {}

  /// Take a round's finished flights and write those whose turn has come; with `last`, all.
  void write(std::vector<Finished>& lines, std::vector<FlightFailure>& failures, bool last) {
    const auto now = std::chrono::steady_clock::now();
    for (Finished& fin : lines) waiting_.emplace(fin.index, Waiting{std::move(fin), now});
    while (!waiting_.empty() && waiting_.begin()->first == next_) take(waiting_.begin());
    const bool held_long = !waiting_.empty() && now - waiting_.begin()->second.since > std::chrono::seconds(1);
    if (last || held_long || waiting_.size() > opt_.max_held_lines) {
      while (!waiting_.empty()) take(waiting_.begin());
    }
    write_all(files_.journal.get(), journal_parts_, opt_.outdir / kJournalName);
    write_all(files_.rows.get(), row_parts_, opt_.outdir / kJournalRowsName);
    taken_.clear();  // their bytes are written
#ifdef SYNC_FILE_RANGE_WRITE
    // Start writing the new pages to disk now, not waiting: the fdatasyncs (each second, and
    // before the rename) then find little left to do.
    (void)::sync_file_range(files_.journal.get(), 0, 0, SYNC_FILE_RANGE_WRITE);
    (void)::sync_file_range(files_.rows.get(), 0, 0, SYNC_FILE_RANGE_WRITE);
#endif
    if (last || now - last_sync_ > std::chrono::seconds(1)) {
      (void)::fdatasync(files_.journal.get());
      last_sync_ = now;
    }
    for (FlightFailure& f : failures) failures_.push_back(std::move(f));
  }

  /// This run's failed flights so far (reused results are not among them).
  const std::vector<FlightFailure>& failures() const { return failures_; }

  /// The flights whose lines (or reuse) have been written so far.
  std::size_t written() const { return written_; }

  /// Journal and row file on disk now (the test hook's marker waits for it).
  void sync() {
    if (::fdatasync(files_.journal.get()) != 0 || ::fdatasync(files_.rows.get()) != 0) {
      throw std::runtime_error(fmt::format("{}: cannot flush: {}", (opt_.outdir / kJournalName).string(), errno_text()));
    }
    last_sync_ = std::chrono::steady_clock::now();
  }

  /// Every flight fitted by this run and written in path order: the journal is results.jsonl
  /// and the row file summary.csv, byte for byte.
  bool in_path_order() const { return !opt_.resume && in_order_ && next_ == loc_.size(); }

  /// Rename the journal and the row file into place (in_path_order() only): what rebuild would
  /// write, without copying it.
  RebuildTotals commit_in_place() {
    const fs::path results = opt_.outdir / kResultsName, summary = opt_.outdir / kSummaryName;
    const fs::path journal = opt_.outdir / kJournalName, rows = opt_.outdir / kJournalRowsName;
    if (::fdatasync(files_.journal.get()) != 0 || ::fdatasync(files_.rows.get()) != 0) {
      throw std::runtime_error(fmt::format("{}: cannot flush: {}", journal.string(), errno_text()));
    }
    // The rows first: until the journal is renamed, a crash leaves it for --resume.
    rename_into_place(rows, summary);
    rename_into_place(journal, results);
    totals_.results_hash = hash_.value();
    return totals_;
  }

  /// Where each flight's line is, in path order: this run's, reused ones, and (after a
  /// stop, with --resume) the earlier result of a flight not reached.
  std::vector<Loc> order(std::size_t& not_done) const {
    std::vector<Loc> order;
    order.reserve(loc_.size());
    not_done = 0;
    for (std::size_t i = 0; i < loc_.size(); ++i) {
      if (examined_[i]) {
        order.push_back(loc_[i]);
        continue;
      }
      ++not_done;
      if (opt_.resume && files_.prev[i].loc.valid()) order.push_back(files_.prev[i].loc);
    }
    return order;
  }

 private:
  struct Waiting {
    Finished fin;
    std::chrono::steady_clock::time_point since;
  };
  using WaitingMap = std::map<std::size_t, Waiting>;

  /// Queue one flight's line and row for this round's writes and record where they will be.
  void take(WaitingMap::iterator it) {
    Finished& fin = it->second.fin;
    const std::size_t i = fin.index;
    if (i != next_) in_order_ = false;
    next_ = i + 1;
    examined_[i] = 1;
    ++written_;
    if (fin.line.empty()) {
      loc_[i] = files_.prev[i].loc;
      waiting_.erase(it);
      return;
    }
    const auto len = static_cast<std::uint32_t>(fin.line.size()), row_len = static_cast<std::uint32_t>(fin.row.size());
    loc_[i] = Loc{kFromJournal, files_.journal_end, len, row_len, kFromRows, files_.rows_end};
    files_.journal_end += fin.line.size() + 1;
    files_.rows_end += fin.row.size() + 1;
    hash_.update(fin.line);
    hash_.update("\n");
    tally(totals_, fin.row);
    taken_.push_back(std::move(fin));
    waiting_.erase(it);
    // Views of the strings where they now stay: a deque's elements never move.
    const Finished& kept = taken_.back();
    journal_parts_.insert(journal_parts_.end(), {kept.line, "\n"});
    row_parts_.insert(row_parts_.end(), {kept.row, "\n"});
  }

  const BatchOptions& opt_;
  ResultFiles& files_;
  std::vector<Loc> loc_;
  std::vector<std::uint8_t> examined_;
  WaitingMap waiting_;
  std::deque<Finished> taken_;  ///< this round's, until written
  std::vector<std::string_view> journal_parts_, row_parts_;
  std::size_t next_ = 0;  ///< the flight after the last one taken
  std::size_t written_ = 0;  ///< flights taken (their bytes are written at the end of each round)
  bool in_order_ = true;
  WordHash hash_;          ///< of the journal as written (results.jsonl's, when renamed)
  RebuildTotals totals_;   ///< of the rows as written
  std::vector<FlightFailure> failures_;
  std::chrono::steady_clock::time_point last_sync_ = std::chrono::steady_clock::now();
};

/// Run the flights; returns when all are done or the run was stopped.
void process_all(const BatchOptions& opt, FlightWork& work, JournalWriter& journal, Hold& hold, Progress& progress,
                 int jobs) {
  const auto stop_requested = [&opt] { return g_stop_signal.load() != 0 || (opt.stop != nullptr && opt.stop->load()); };
  std::exception_ptr worker_failure, main_failure;
  std::thread driver = start_driver(jobs, work, stop_requested, worker_failure);
  try {
    std::vector<Finished> lines;
    std::vector<FlightFailure> failures;
    for (bool last = false; !last;) {
      last = work.handoff.wait_and_take(lines, failures);
      journal.write(lines, failures, last);
      hold.written(journal.written(), [&journal] { journal.sync(); });
      lines.clear();
      failures.clear();
      progress.update(work.count.done.load(), work.count.processed.load(), work.count.failed.load());
    }
  } catch (...) {
    main_failure = std::current_exception();
    g_stop_signal.store(SIGTERM);  // stop the workers: the journal cannot be written
  }
  driver.join();
  progress.finish();
  if (main_failure) std::rethrow_exception(main_failure);
  if (worker_failure) std::rethrow_exception(worker_failure);
}

// --- 4. The end ----------------------------------------------------------------------------------

void print_last_line(const BatchOptions& opt, const BatchStats& s, std::size_t in_results, std::ostream& err) {
  const std::string shard = opt.shard.count > 1 ? fmt::format(" (shard {}/{})", opt.shard.index, opt.shard.count) : "";
  const std::string results = (opt.outdir / kResultsName).string();
  if (s.stopped) {
    err << fmt::format(
        "{} batch: stopped by {}{}: {} of {} flights done ({} ok, {} failed; {} fitted, {} reused) in {:.1f} s; {} "
        "has {} results; finish with --resume\n",
        kProgram, s.signal != 0 ? signal_name(s.signal) : "request", shard, s.ok + s.failed, s.total, s.ok, s.failed,
        s.fitted, s.reused, s.seconds, results, in_results);
  } else {
    err << fmt::format("{} batch: {} flights{}: {} ok, {} failed; {} fitted, {} reused; {:.1f} s, {}; results in {}\n",
                       kProgram, s.total, shard, s.ok, s.failed, s.fitted, s.reused, s.seconds,
                       rate_text(static_cast<double>(s.fitted), s.seconds), results);
  }
  err.flush();
}

}  // namespace

int BatchStats::exit_status() const {
  if (signal != 0) return 128 + signal;
  if (stopped) return 128 + SIGTERM;
  return failed > 0 || missing > 0 ? kExitSomeFailed : kExitOk;
}

BatchStats run_batch(const BatchOptions& opt, std::ostream& err) {
  const auto t0 = std::chrono::steady_clock::now();
  validate(opt);
  const TestHold& hook = TestHold::from_environment();
  const ShardWork shard = shard_work(opt);
  const std::size_t n = shard.flights.size();
  prepare_outdir(opt.outdir);
  const Fd lock = lock_outdir(opt.outdir);
  begin_shard(opt.outdir, shard.record);
  ResultFiles files = open_result_files(opt, shard.flights);

  const int jobs = concurrency(opt.jobs);
  const SignalGuard signals(opt.handle_signals);
  Handoff handoff;
  Counters count;
  Hold hold(hook, opt.outdir, n);
  FlightWork work{opt, shard.flights, files.prev, handoff, count, hold, {}};
  Progress progress(err, progress_style(opt.progress, err), n, "lever-fit batch", opt.progress_interval_s);
  JournalWriter journal(opt, files, n);
  process_all(opt, work, journal, hold, progress, jobs);

  BatchStats stats;
  stats.total = n;
  stats.fitted = count.processed.load();
  stats.reused = count.reused.load();
  stats.failed = count.failed.load();
  stats.ok = count.ok.load();
  stats.signal = g_stop_signal.load();
  stats.stopped = stats.signal != 0 || (opt.stop != nullptr && opt.stop->load());
  RebuildTotals totals;
  stats.in_place = !stats.stopped && journal.in_path_order();
  if (stats.in_place) {
    totals = journal.commit_in_place();
  } else {
    const std::vector<Loc> order = journal.order(stats.not_done);
    totals = rebuild(order, {files.results ? files.results.get() : -1, files.journal.get(), files.rows.get()},
                     opt.outdir, jobs);
  }
  files = ResultFiles{};
  ::unlink((opt.outdir / kJournalName).c_str());
  ::unlink((opt.outdir / kJournalRowsName).c_str());
  fsync_folder(opt.outdir);
  if (!stats.stopped) {
    finish_shard(opt.outdir, DoneRecord{opt.shard, shard.record.archive_id(), totals.ok + totals.failed, totals.ok,
                                        totals.failed, totals.results_hash, true});
    if (!opt.summary_plot.empty()) {
      const std::string part = opt.shard.count > 1 ? fmt::format(" (shard {}/{})", opt.shard.index, opt.shard.count) : "";
      write_mallaunch_histogram(opt.summary_plot, totals.rates,
                                fmt::format("{} flights{} ({} failed)", totals.ok + totals.failed, part, totals.failed));
    }
  }
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (const std::string& line :
       failure_report_lines(journal.failures(), kMaxPrintedErrors, (opt.outdir / kSummaryName).string())) {
    err << kProgram << ": " << line << '\n';
  }
  print_last_line(opt, stats, totals.ok + totals.failed, err);
  return stats;
}

}  // namespace lever
