// The work list of a batch (work_list.hpp; docs/batch.md, "Inputs").
#include "lever/batch/work_list.hpp"

#include <algorithm>
#include <cerrno>
#include <bit>
#include <cstring>
#include <charconv>
#include <fstream>
#include <iterator>
#include <optional>
#include <stdexcept>
#include <system_error>

#include <fmt/format.h>

#include "lever/batch/files.hpp"
#include "lever/error_status.hpp"
#include "lever/io/file.hpp"
#include "lever/quote.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

namespace fs = std::filesystem;

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

bool is_preset(const std::string& name) {
  static const std::vector<std::string> presets = preset_names();
  return std::find(presets.begin(), presets.end(), name) != presets.end();
}

/// Split one manifest line into cells ("..." quoting with "" for a quote).
std::vector<std::string> split_cells_impl(std::string_view line) {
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
  const auto cells = split_cells_impl(*line);
  return !cells.empty() && cells.front() == "path";
}

std::string normal(const fs::path& p) {
  std::string s = p.lexically_normal().generic_string();
  if (s.size() > 1 && s.back() == '/') s.pop_back();
  return s.empty() ? std::string(".") : s;
}

void read_manifest(const fs::path& manifest, std::vector<BatchFlight>& out) {
  const std::string name = manifest.string();
  std::string text;
  const int error = read_whole_file(manifest, text);
  if (error == kReadFailed || error == EISDIR) throw InputError(name, 0, 0, "cannot read the manifest");
  if (error != 0) throw InputError(name, 0, 0, "cannot open the manifest");
  std::vector<BatchFlight> flights = parse_manifest(text, name, manifest.parent_path());
  std::move(flights.begin(), flights.end(), std::back_inserter(out));
}

/// A file name whose extension is ".csv" in any case (the name does not start with '.').
bool csv_leaf(std::string_view leaf) {
  if (leaf.size() < 5 || leaf[leaf.size() - 4] != '.') return false;
  const std::string_view ext = leaf.substr(leaf.size() - 3);
  return std::equal(ext.begin(), ext.end(), "csv", [](char a, char b) {
    return std::tolower(static_cast<unsigned char>(a)) == b;
  });
}

void walk_folder(const fs::path& root, const std::string& root_text, std::vector<BatchFlight>& out) {
  std::error_code ec;
  fs::recursive_directory_iterator it(root, fs::directory_options::skip_permission_denied, ec), end;
  if (ec) throw UsageError(fmt::format("{}: cannot list the folder: {}", root_text, ec.message()));
  std::string root_prefix = normal(fs::path(root_text));  // what each path starts with
  if (root_prefix == ".") {
    root_prefix.clear();
  } else if (root_prefix.back() != '/') {
    root_prefix += '/';
  }
  for (; it != end; it.increment(ec)) {
    if (ec) throw UsageError(fmt::format("{}: cannot list the folder: {}", root_text, ec.message()));
    const fs::path& p = it->path();
    const std::string_view native(p.native());
    const std::string_view leaf = native.substr(native.rfind('/') + 1);  // the whole text when no '/'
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
    if (!it->is_regular_file(ec) || !csv_leaf(leaf)) continue;
    // The entry's path is the root's text, a '/' and names read from the folders: the part
    // after the root is normal already, only the root needs normalising (once).
    std::string_view tail = native;
    tail.remove_prefix(std::min(root.native().size(), tail.size()));
    while (!tail.empty() && tail.front() == '/') tail.remove_prefix(1);
    BatchFlight f;
    f.rel = std::string(tail);
    f.path = root_prefix + f.rel;
    out.push_back(std::move(f));
  }
}

}  // namespace

std::string hash_string(std::uint64_t h) { return fmt::format("fnv1a64:{:016x}", h); }

std::string word_hash_string(std::uint64_t h) { return fmt::format("fnv1a64w:{:016x}", h); }

void WordHash::update(std::string_view bytes) {
  size_ += bytes.size();
  std::size_t i = 0;
  while (pending_bytes_ > 0 && pending_bytes_ < 8 && i < bytes.size()) {
    pending_ |= std::uint64_t{static_cast<std::uint8_t>(bytes[i++])} << (8 * pending_bytes_++);
  }
  if (pending_bytes_ == 8) {
    h_ = (h_ ^ pending_) * kFnvPrime;
    pending_ = 0;
    pending_bytes_ = 0;
  }
  for (; i + 8 <= bytes.size(); i += 8) {
    std::uint64_t word = 0;
    std::memcpy(&word, bytes.data() + i, sizeof word);  // one load; the value is little-endian
    if constexpr (std::endian::native == std::endian::big) word = __builtin_bswap64(word);
    h_ = (h_ ^ word) * kFnvPrime;
  }
  for (; i < bytes.size(); ++i) {
    pending_ |= std::uint64_t{static_cast<std::uint8_t>(bytes[i])} << (8 * pending_bytes_++);
  }
}

std::uint64_t WordHash::value() const {
  std::uint64_t h = h_;
  if (pending_bytes_ > 0) h = (h ^ pending_) * kFnvPrime;
  return (h ^ size_) * kFnvPrime;
}

ShardSpec parse_shard(std::string_view text) {
  const auto bad = [&]() -> ShardSpec {
    throw UsageError(fmt::format("--shard: {} is not I/N with 1 <= I <= N (e.g. 3/8)", quote_input(text)));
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


std::vector<std::string> split_csv_cells(std::string_view line) { return split_cells_impl(line); }

std::vector<BatchFlight> parse_manifest(std::string_view text, const std::string& name, const fs::path& dir) {
  std::vector<BatchFlight> out;
  int line_no = 0;
  int col_path = -1, col_rocket = -1, col_flight = -1;
  std::size_t columns = 0;
  while (!text.empty()) {
    const std::size_t nl = text.find('\n');
    const std::string_view raw = text.substr(0, nl);
    text.remove_prefix(nl == std::string_view::npos ? text.size() : nl + 1);
    ++line_no;
    const std::string_view t = trim(raw);
    if (t.empty() || t.front() == '#') continue;
    const std::vector<std::string> cells = split_cells_impl(t);
    if (col_path < 0) {
      columns = cells.size();
      for (std::size_t c = 0; c < cells.size(); ++c) {
        const int ci = static_cast<int>(c);
        int* slot = cells[c] == "path" ? &col_path : cells[c] == "rocket" ? &col_rocket : cells[c] == "flight" ? &col_flight : nullptr;
        if (slot == nullptr) {
          throw InputError(name, line_no, 1, fmt::format("unknown manifest column {} (columns: path,rocket[,flight])", quote_input(cells[c])));
        }
        if (*slot >= 0) throw InputError(name, line_no, 1, fmt::format("manifest column {} given twice", quote_input(cells[c])));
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
  return out;
}

std::vector<BatchFlight> collect_flights(const std::vector<std::string>& inputs) {
  std::vector<BatchFlight> all;
  for (const std::string& input : inputs) {
    std::error_code ec;
    const fs::path p(input);
    const auto st = fs::status(p, ec);
    if (ec || !fs::exists(st)) throw UsageError(fmt::format("{}: no such file or folder", input));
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
        throw UsageError(
            fmt::format("{}: listed twice with different rockets ({} and {})", f.path, quote_input(u.rocket), quote_input(f.rocket)));
      }
      if (u.flight.empty()) u.flight = f.flight;
      continue;
    }
    unique.push_back(std::move(f));
  }
  return unique;
}

}  // namespace lever
