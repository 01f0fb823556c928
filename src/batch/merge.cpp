// `lever-fit merge` (batch.hpp): the shards of one archive joined into one output folder,
// after the checks that keep a merge from being silently partial (completeness.hpp;
// docs/batch.md, "Finished or not").
#include "lever/batch/batch.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <iterator>
#include <map>
#include <ostream>
#include <stdexcept>
#include <tuple>

#include <fmt/format.h>

#include "lever/batch/completeness.hpp"
#include "lever/batch/detail/parallel.hpp"
#include "lever/batch/detail/store.hpp"
#include "lever/batch/files.hpp"
#include "lever/error_status.hpp"
#include "lever/report/plot_histogram.hpp"
#include "lever/report/plot_session.hpp"

namespace lever {

using namespace detail;

namespace {

constexpr const char* kProgram = "lever-fit";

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
  // The hash its done.json was written with: WordHash, or fnv1a64 from an older lever-fit.
  const bool word_hash = !f.done || f.done->results_word_hash;
  WordHash words;
  std::uint64_t bytes_hash = kFnvOffset;
  int line_no = 0;
  const std::uint64_t complete = scan_lines(r.fd.get(), [&](std::string_view line, std::uint64_t off) {
    ++line_no;
    if (word_hash) {
      words.update(line);
      words.update("\n");
    } else {
      bytes_hash = fnv1a64("\n", fnv1a64(line, bytes_hash));
    }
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
  const std::uint64_t hash = word_hash ? words.value() : bytes_hash;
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

/// The result lines of every folder; refuses an unfinished or missing shard unless partial
/// merges are allowed. `complete[I]` tells whether shard I is finished.
std::vector<FolderResults> read_results(const std::vector<ShardFolder>& folders, const MergeOptions& opt,
                                        std::vector<bool>& complete, std::ostream& err) {
  const int count = folders.front().record.shard.count;
  complete.assign(static_cast<std::size_t>(count) + 1, false);
  std::vector<FolderResults> results;
  for (std::size_t d = 0; d < folders.size(); ++d) {
    results.push_back(read_folder_results(folders[d], d));
    const ShardSpec& s = folders[d].record.shard;
    complete[static_cast<std::size_t>(s.index)] = results.back().finished;
    if (results.back().finished) continue;
    if (!opt.allow_partial) {
      throw InputError(folders[d].dir.string(), 0, 0,
                       fmt::format("shard {}/{} did not finish ({}); finish it with `lever-fit batch ... --shard {}/{} "
                                   "--resume`, or merge with --allow-partial",
                                   s.index, s.count, results.back().why_not, s.index, s.count));
    }
    err << fmt::format("{} merge: warning: {}: shard {}/{} did not finish ({}); merged as it is\n", kProgram,
                       folders[d].dir.string(), s.index, s.count, results.back().why_not);
  }
  if (const std::vector<int> absent = missing_shards(folders); !absent.empty() && !opt.allow_partial) {
    throw InputError(fmt::format("shard {}/{}", absent.front(), count), 0, 0,
                     fmt::format("missing: none of the {} folders given holds it ({} of {} shards missing); merge "
                                 "with --allow-partial to go without",
                                 folders.size(), absent.size(), count));
  }
  return results;
}

void check_merge_options(const MergeOptions& opt) {
  if (opt.dirs.empty()) throw UsageError("no OUTDIR to merge");
  if (opt.outdir.empty()) throw UsageError("no output folder (-o OUT)");
  if (opt.summary_plot.empty()) return;
  try {
    check_plot_name(opt.summary_plot);
  } catch (const std::invalid_argument& e) {
    throw UsageError(fmt::format("--summary-plot: {}", e.what()));
  }
}

}  // namespace

BatchStats run_merge(const MergeOptions& opt, std::ostream& err) {
  const auto t0 = std::chrono::steady_clock::now();
  check_merge_options(opt);
  std::vector<ShardFolder> folders;
  for (const fs::path& dir : opt.dirs) folders.push_back(read_shard_folder(dir));
  check_same_job(folders);
  std::vector<bool> complete;
  std::vector<FolderResults> results = read_results(folders, opt, complete, err);
  std::vector<MergeEntry> entries;
  for (FolderResults& r : results) std::move(r.entries.begin(), r.entries.end(), std::back_inserter(entries));
  check_each_flight_once(entries, folders);
  const auto missing = missing_flights(folders.front().record, entries, complete);
  std::vector<Loc> order;
  order.reserve(entries.size());
  for (const MergeEntry& e : entries) order.push_back(e.loc);
  entries = {};

  prepare_outdir(opt.outdir);
  const Fd lock = lock_outdir(opt.outdir);
  ShardRecord whole = folders.front().record;
  whole.shard = ShardSpec{1, 1};
  begin_shard(opt.outdir, whole);
  std::vector<int> fds;
  for (const FolderResults& r : results) fds.push_back(r.fd ? r.fd.get() : -1);
  const RebuildTotals totals = rebuild(order, fds, opt.outdir, concurrency(0));
  if (missing.empty()) {
    finish_shard(opt.outdir, DoneRecord{whole.shard, whole.archive_id(), order.size(), totals.ok, totals.failed,
                                        totals.results_hash, true});
  }
  for (const auto& [rel, shard] : missing) {
    err << fmt::format("{} merge: missing {} (shard {}/{})\n", kProgram, rel, shard, folders.front().record.shard.count);
  }
  if (!opt.summary_plot.empty()) {
    write_mallaunch_histogram(opt.summary_plot, totals.rates,
                              fmt::format("{} flights ({} failed)", totals.ok + totals.failed, totals.failed));
  }
  BatchStats stats;
  stats.total = order.size();
  stats.ok = totals.ok;
  stats.failed = totals.failed;
  stats.missing = missing.size();
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  err << fmt::format("{} merge: {} flights from {} folders: {} ok, {} failed{}; results in {}\n", kProgram,
                     stats.total, folders.size(), stats.ok, stats.failed,
                     missing.empty() ? std::string() : fmt::format("; {} flights missing (listed above)", missing.size()),
                     (opt.outdir / kResultsName).string());
  err.flush();
  return stats;
}

}  // namespace lever
