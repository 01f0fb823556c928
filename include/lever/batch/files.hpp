#pragma once
// The names of the files in a batch output folder (docs/batch.md, "Outputs").

namespace lever {

inline constexpr const char* kResultsName = "results.jsonl";  ///< one result line per flight
inline constexpr const char* kSummaryName = "summary.csv";    ///< one row per flight
inline constexpr const char* kJournalName = "journal.jsonl";  ///< results as they come (a run in progress)
inline constexpr const char* kJournalRowsName = "journal-rows.csv";  ///< their summary rows, beside them
inline constexpr const char* kLockName = ".lever-batch.lock";
inline constexpr const char* kShardFileName = "shard.json";   ///< what the folder is a part of
inline constexpr const char* kDoneFileName = "done.json";     ///< written last by a finished run

}  // namespace lever
