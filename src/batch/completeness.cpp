// Shard and done records of a batch output folder (completeness.hpp; docs/batch.md).
#include "lever/batch/completeness.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "lever/errors.hpp"
#include "lever/io/atomic_file.hpp"
#include "lever/io/file.hpp"

namespace lever {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

namespace {

/// "PREFIX<16 hex digits>" -> the hash, nullopt for anything else.
std::optional<std::uint64_t> hash_with_prefix(const ojson& v, std::string_view prefix) {
  if (!v.is_string()) return std::nullopt;
  const std::string& s = v.get_ref<const std::string&>();
  std::uint64_t h = 0;
  if (s.size() != prefix.size() + 16 || s.compare(0, prefix.size(), prefix) != 0) return std::nullopt;
  const auto r = std::from_chars(s.data() + prefix.size(), s.data() + s.size(), h, 16);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return std::nullopt;
  return h;
}

std::uint64_t parse_hash_text(const ojson& v, const std::string& source, const char* key) {
  if (const auto h = hash_with_prefix(v, "fnv1a64:")) return *h;
  throw InputError(source, 0, 0, fmt::format("'{}' is not a \"fnv1a64:<16 hex digits>\" hash", key));
}

/// j[key], or null when j is not an object or has no such key (const operator[] would assert).
const ojson& member(const ojson& j, const char* key) {
  static const ojson kNull;
  if (!j.is_object()) return kNull;
  const auto it = j.find(key);
  return it == j.end() ? kNull : *it;
}

ojson shard_json(const ShardSpec& s) { return ojson{{"index", s.index}, {"count", s.count}}; }

ShardSpec shard_from(const ojson& j, const std::string& source) {
  const auto it = j.find("shard");
  if (it == j.end() || !member(*it, "index").is_number_integer() || !member(*it, "count").is_number_integer()) {
    throw InputError(source, 0, 0, "no shard {\"index\", \"count\"}");
  }
  ShardSpec s{member(*it, "index").get<int>(), member(*it, "count").get<int>()};
  if (s.count < 1 || s.index < 1 || s.index > s.count) {
    throw InputError(source, 0, 0, fmt::format("shard {}/{} is not I/N with 1 <= I <= N", s.index, s.count));
  }
  return s;
}

ojson parse_object(std::string_view text, const std::string& source, std::string_view schema) {
  ojson j = ojson::parse(text.begin(), text.end(), nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw InputError(source, 0, 0, "not a JSON object");
  if (j.value("schema", std::string()) != schema) {
    throw InputError(source, 0, 0, fmt::format("schema is not \"{}\"", schema));
  }
  return j;
}

std::string shard_text(const ShardSpec& s) { return fmt::format("{}/{}", s.index, s.count); }

}  // namespace

std::uint64_t ShardRecord::archive_id() const {
  std::uint64_t h = kFnvOffset;
  for (const std::string& rel : archive) {
    h = fnv1a64(rel, h);
    h = fnv1a64("\n", h);
  }
  return h;
}

bool ShardRecord::same_job(const ShardRecord& other) const {
  return diagnose == other.diagnose && rocket == other.rocket && archive == other.archive;
}

std::string shard_record_json(const ShardRecord& r) {
  ojson j;
  j["schema"] = kShardSchema;
  j["shard"] = shard_json(r.shard);
  j["options"] = ojson{{"diagnose", r.diagnose}, {"rocket", r.rocket}};
  j["archive"] = ojson{{"count", r.archive.size()}, {"id", hash_string(r.archive_id())}, {"flights", r.archive}};
  return j.dump(-1, ' ', false, ojson::error_handler_t::replace) + "\n";
}

ShardRecord parse_shard_record(std::string_view text, const std::string& source) {
  const ojson j = parse_object(text, source, kShardSchema);
  ShardRecord r;
  r.shard = shard_from(j, source);
  const auto opt = j.find("options");
  if (opt == j.end() || !opt->is_object() || !member(*opt, "diagnose").is_boolean() || !member(*opt, "rocket").is_string()) {
    throw InputError(source, 0, 0, "no options {\"diagnose\", \"rocket\"}");
  }
  r.diagnose = member(*opt, "diagnose").get<bool>();
  r.rocket = member(*opt, "rocket").get<std::string>();
  const auto arc = j.find("archive");
  if (arc == j.end() || !arc->is_object() || !member(*arc, "flights").is_array()) {
    throw InputError(source, 0, 0, "no archive {\"count\", \"id\", \"flights\"}");
  }
  for (const ojson& f : member(*arc, "flights")) {
    if (!f.is_string()) throw InputError(source, 0, 0, "an archive flight is not a string");
    r.archive.push_back(f.get<std::string>());
  }
  if (!std::is_sorted(r.archive.begin(), r.archive.end())) throw InputError(source, 0, 0, "archive flights not sorted");
  // The id and count are redundant on purpose (readable by people and scripts); a mismatch
  // means the file was edited or torn.
  if (parse_hash_text(member(*arc, "id"), source, "archive.id") != r.archive_id() ||
      !member(*arc, "count").is_number_unsigned() || member(*arc, "count").get<std::size_t>() != r.archive.size()) {
    throw InputError(source, 0, 0, "archive id or count does not match its flights");
  }
  return r;
}

std::string done_record_json(const DoneRecord& r) {
  ojson j;
  j["schema"] = kDoneSchema;
  j["shard"] = shard_json(r.shard);
  j["archive_id"] = hash_string(r.archive_id);
  j["flights"] = r.flights;
  j["ok"] = r.ok;
  j["failed"] = r.failed;
  j["results"] = r.results_word_hash ? word_hash_string(r.results_hash) : hash_string(r.results_hash);
  return j.dump() + "\n";
}

DoneRecord parse_done_record(std::string_view text, const std::string& source) {
  const ojson j = parse_object(text, source, kDoneSchema);
  DoneRecord r;
  r.shard = shard_from(j, source);
  r.archive_id = parse_hash_text(j.value("archive_id", ojson()), source, "archive_id");
  // "fnv1a64w:" today (WordHash); "fnv1a64:" from older runs, still checked.
  const ojson results = j.value("results", ojson());
  if (const auto h = hash_with_prefix(results, "fnv1a64w:")) {
    r.results_hash = *h;
  } else {
    r.results_hash = parse_hash_text(results, source, "results");
    r.results_word_hash = false;
  }
  for (const auto& [key, slot] : {std::pair{"flights", &r.flights}, std::pair{"ok", &r.ok}, std::pair{"failed", &r.failed}}) {
    const auto it = j.find(key);
    if (it == j.end() || !it->is_number_unsigned()) throw InputError(source, 0, 0, fmt::format("no count '{}'", key));
    *slot = it->get<std::size_t>();
  }
  return r;
}

void begin_shard(const fs::path& outdir, const ShardRecord& record) {
  const fs::path done = outdir / kDoneFileName;
  if (::unlink(done.c_str()) != 0 && errno != ENOENT) {
    throw std::runtime_error(fmt::format("{}: cannot remove: {}", done.string(), std::strerror(errno)));
  }
  fsync_folder(outdir);
  write_file_atomically(outdir / kShardFileName, shard_record_json(record));
  fsync_folder(outdir);
}

void finish_shard(const fs::path& outdir, const DoneRecord& record) {
  write_file_atomically(outdir / kDoneFileName, done_record_json(record));
  fsync_folder(outdir);
}

ShardFolder read_shard_folder(const fs::path& dir) {
  ShardFolder f;
  f.dir = dir;
  const fs::path shard = dir / kShardFileName;
  const auto text = try_read_whole_file(shard);
  if (!text) {
    throw InputError(dir.string(), 0, 0,
                     fmt::format("no {}: not the output folder of a lever-fit batch run (or written by a lever-fit "
                                 "without completeness records; run it again)",
                                 kShardFileName));
  }
  f.record = parse_shard_record(*text, shard.string());
  const fs::path done = dir / kDoneFileName;
  if (const auto d = try_read_whole_file(done)) f.done = parse_done_record(*d, done.string());
  return f;
}

void check_same_job(const std::vector<ShardFolder>& folders) {
  if (folders.empty()) return;
  const ShardFolder& first = folders.front();
  std::map<int, const ShardFolder*> by_index;
  for (const ShardFolder& f : folders) {
    const std::string name = f.dir.string();
    if (f.record.shard.count != first.record.shard.count) {
      throw InputError(name, 0, 0,
                       fmt::format("shard {} of another count than {} (shard {})", shard_text(f.record.shard),
                                   first.dir.string(), shard_text(first.record.shard)));
    }
    if (f.record.archive != first.record.archive) {
      throw InputError(name, 0, 0,
                       fmt::format("shard of another archive ({} flights, id {}) than {} ({} flights, id {})",
                                   f.record.archive.size(), hash_string(f.record.archive_id()), first.dir.string(),
                                   first.record.archive.size(), hash_string(first.record.archive_id())));
    }
    if (!f.record.same_job(first.record)) {
      throw InputError(name, 0, 0,
                       fmt::format("shard run with other options (--diagnose {}, --rocket '{}') than {} (--diagnose "
                                   "{}, --rocket '{}')",
                                   f.record.diagnose, f.record.rocket, first.dir.string(), first.record.diagnose,
                                   first.record.rocket));
    }
    const auto [it, fresh] = by_index.emplace(f.record.shard.index, &f);
    if (!fresh) {
      throw InputError(name, 0, 0,
                       fmt::format("shard {} given twice (also {})", shard_text(f.record.shard), it->second->dir.string()));
    }
  }
}

std::vector<int> missing_shards(const std::vector<ShardFolder>& folders) {
  if (folders.empty()) return {};
  const int count = folders.front().record.shard.count;
  std::vector<bool> have(static_cast<std::size_t>(count) + 1, false);
  for (const ShardFolder& f : folders) have[static_cast<std::size_t>(f.record.shard.index)] = true;
  std::vector<int> missing;
  for (int i = 1; i <= count; ++i) {
    if (!have[static_cast<std::size_t>(i)]) missing.push_back(i);
  }
  return missing;
}

}  // namespace lever
