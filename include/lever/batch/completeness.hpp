#pragma once
// Whether a batch output folder holds its whole shard (docs/batch.md, "Finished or not").
//
// Every run of `lever-fit batch` writes OUTDIR/shard.json before its first fit: the shard
// spec I/N, the options that decide the results, and the archive (the whole work list before
// the shard cut, by relative path). Only a run that finished every flight of its shard writes
// OUTDIR/done.json, as its very last step; every run removes it first. `lever-fit merge` reads
// both and refuses what would make a merged result silently partial.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "lever/batch/files.hpp"
#include "lever/batch/work_list.hpp"

namespace lever {

inline constexpr std::string_view kShardSchema = "lever-fit-shard/1";
inline constexpr std::string_view kDoneSchema = "lever-fit-shard-done/1";

/// What a shard is a part of: written at the start of a run.
struct ShardRecord {
  ShardSpec shard{};
  bool diagnose = false;
  std::string rocket;                 ///< the --rocket argument ("" when none)
  std::vector<std::string> archive;   ///< relative path of every flight of the archive, sorted

  /// FNV-1a 64 of the sorted relative paths, each followed by '\n': the archive's identity,
  /// independent of how its folder was spelled on the command line.
  std::uint64_t archive_id() const;
  /// Options and archive equal (the shard spec aside): parts of one job.
  bool same_job(const ShardRecord& other) const;
};

/// What a finished run wrote last.
struct DoneRecord {
  ShardSpec shard{};
  std::uint64_t archive_id = 0;
  std::size_t flights = 0;  ///< result lines in results.jsonl
  std::size_t ok = 0;
  std::size_t failed = 0;
  std::uint64_t results_hash = 0;  ///< WordHash of results.jsonl's bytes ("fnv1a64w:")
  /// False for a record an older lever-fit wrote: its "fnv1a64:" is fnv1a64 of the bytes.
  bool results_word_hash = true;
};

std::string shard_record_json(const ShardRecord& record);
/// Throws InputError naming `source` when the text is not a shard record.
ShardRecord parse_shard_record(std::string_view text, const std::string& source);

std::string done_record_json(const DoneRecord& record);
/// Throws InputError naming `source` when the text is not a done record.
DoneRecord parse_done_record(std::string_view text, const std::string& source);

/// Start of a run in OUTDIR (which the caller has locked): done.json removed (and the removal
/// made durable) before shard.json is replaced, so that no crash leaves a stale done marker.
void begin_shard(const std::filesystem::path& outdir, const ShardRecord& record);
/// End of a complete run: done.json written atomically, after the final results.
void finish_shard(const std::filesystem::path& outdir, const DoneRecord& record);

/// A batch output folder as merge sees it before reading its results.
struct ShardFolder {
  std::filesystem::path dir;
  ShardRecord record;
  std::optional<DoneRecord> done;  ///< as found; whether it matches is checked against the results
};

/// Throws InputError when OUTDIR has no readable shard.json.
ShardFolder read_shard_folder(const std::filesystem::path& dir);

/// The checks that no --allow-partial waives: every folder a shard of the same job and count,
/// no shard index twice. Throws InputError naming the offending folder.
void check_same_job(const std::vector<ShardFolder>& folders);

/// Shard indices 1..N that no folder holds.
std::vector<int> missing_shards(const std::vector<ShardFolder>& folders);

}  // namespace lever
