#pragma once
// The work list of a batch: which flights, under which names, with which rockets, and which
// shard each belongs to (docs/batch.md, "Inputs" and "Shards on many machines").

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace lever {

// --- Hashing -----------------------------------------------------------------------------

inline constexpr std::uint64_t kFnvOffset = 14695981039346656037ull;
inline constexpr std::uint64_t kFnvPrime = 1099511628211ull;

/// FNV-1a, 64 bits, continuing from `h`.
constexpr std::uint64_t fnv1a64(std::string_view bytes, std::uint64_t h = kFnvOffset) {
  for (const char c : bytes) {
    h ^= static_cast<std::uint8_t>(c);
    h *= kFnvPrime;
  }
  return h;
}

/// "fnv1a64:" and 16 lower-case hex digits.
std::string hash_string(std::uint64_t h);

/// FNV-1a 64 over 8-byte little-endian words instead of bytes (the last partial word padded
/// with zeros), then over the byte count: done.json's check of results.jsonl ("fnv1a64w:"),
/// eight times fewer serial multiplications than fnv1a64 over ~6 KB a flight. Fed in pieces
/// of any size, it gives the value of the whole at once.
class WordHash {
 public:
  void update(std::string_view bytes);
  std::uint64_t value() const;

 private:
  std::uint64_t h_ = kFnvOffset;
  std::uint64_t pending_ = 0;   ///< the bytes of an unfinished word, little-endian
  unsigned pending_bytes_ = 0;  ///< how many (0-7)
  std::uint64_t size_ = 0;
};

/// "fnv1a64w:" and 16 lower-case hex digits.
std::string word_hash_string(std::uint64_t h);

// --- Shards --------------------------------------------------------------------------------

/// `--shard I/N`: the I-th of N shares, 1 <= I <= N.
struct ShardSpec {
  int index = 1;
  int count = 1;
};

/// Parse "I/N" (1 <= I <= N). Throws std::invalid_argument with a one-line message.
ShardSpec parse_shard(std::string_view text);

/// The share (1..count) a relative path belongs to: splitmix64(FNV-1a 64 of the path's
/// bytes, '/' separated) mod count, plus one. Depends on the path only.
int shard_of(std::string_view relative_path, int count);

// --- Flights -------------------------------------------------------------------------------

/// One flight of the work list.
struct BatchFlight {
  std::string path;    ///< as opened (and as in the report): INPUT folder / relative path
  std::string rel;     ///< relative to its INPUT folder or manifest: the shard key
  std::string rocket;  ///< manifest rocket (preset, or path resolved against the manifest's folder)
  std::string flight;  ///< manifest flight label (empty: none)
};

/// Expand INPUT arguments: a folder is searched recursively for *.csv files (a manifest
/// found inside is a flight file like any other); a file whose first line that is not a
/// comment is a header starting with `path` is a manifest `path,rocket[,flight]` (relative
/// paths against the manifest's folder); any other file is one flight. The list is sorted by
/// path, without duplicates. Throws std::invalid_argument (missing INPUT, conflicting
/// rockets for one path) and InputError (malformed manifest).
std::vector<BatchFlight> collect_flights(const std::vector<std::string>& inputs);

/// The flights of a manifest's text (`source` names it in errors; relative paths are taken
/// against `dir`), in file order. Throws InputError(source, line, column, problem).
std::vector<BatchFlight> parse_manifest(std::string_view text, const std::string& source,
                                        const std::filesystem::path& dir);

/// One CSV line split into cells: `"..."` quoting with `""` for a quote; unquoted cells are
/// trimmed of blanks.
std::vector<std::string> split_csv_cells(std::string_view line);

}  // namespace lever
