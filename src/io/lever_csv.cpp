// lever-csv v1 (docs/formats.md section 1): strict reading and writing of optical-lever
// samples. Reading is strict on purpose: a silently misread angle would bias the fit, so every
// doubtful line is rejected with its line and CSV field index. The spreadsheet dialects (';'
// with decimal commas, tabs, quoted cells, padded comment lines) are read by the rules of
// docs/formats.md, "Spreadsheet dialects": the delimiter from the header line, one decimal mark
// per file, a decimal comma only where it cannot be the delimiter.
#include "lever/io/lever_csv.hpp"

#include <algorithm>
#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <cstdint>
#include <map>
#include <numbers>
#include <optional>
#include <ostream>
#include <set>
#include <stdexcept>
#include <system_error>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/io/file.hpp"
#include "lever/nearest_word.hpp"
#include "lever/quote.hpp"

namespace lever {
namespace {

constexpr std::string_view kExpectedColumns =
    "time_s|time_ms, pitch_rad|pitch_mrad|pitch_deg, yaw_rad|yaw_mrad|yaw_deg";

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

bool is_blank(std::string_view s) { return trim(s).empty(); }

/// Strict number: the whole (trimmed) cell must be a decimal floating-point literal.
/// A leading '+' is tolerated because spreadsheets write it; "inf"/"nan" parse here and are
/// rejected by the caller with a clearer message.
std::optional<double> parse_number(std::string_view cell, bool* out_of_range = nullptr) {
  if (cell.size() >= 2 && cell[0] == '+' && cell[1] != '-' && cell[1] != '+') cell.remove_prefix(1);
  if (cell.empty()) return std::nullopt;
  double value = 0.0;
  const char* end = cell.data() + cell.size();
  const auto [ptr, ec] = std::from_chars(cell.data(), end, value, std::chars_format::general);
  if (ptr != end) return std::nullopt;
  if (ec == std::errc::result_out_of_range) {
    if (out_of_range != nullptr) *out_of_range = true;
    return std::nullopt;
  }
  if (ec != std::errc()) return std::nullopt;
  return value;
}

/// A cell written with a decimal comma ("0,872") read as parse_number reads "0.872". The
/// caller has made sure the cell has no '.' as well (a thousands separator is refused).
std::optional<double> parse_decimal_comma(std::string_view cell, bool* out_of_range) {
  std::array<char, 128> small{};
  std::string large;
  char* buffer = small.data();
  if (cell.size() > small.size()) {
    large.resize(cell.size());
    buffer = large.data();
  }
  std::copy(cell.begin(), cell.end(), buffer);
  std::replace(buffer, buffer + cell.size(), ',', '.');
  return parse_number(std::string_view(buffer, cell.size()), out_of_range);
}

/// Shortest text that reads back as exactly `v`, with a ".0" so it looks like a decimal.
std::string exact(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eEni") == std::string::npos) s += ".0";
  return s;
}

enum class Quantity { time, pitch, yaw };

struct Column {
  Quantity quantity;
  std::string name;  ///< as written in the header, e.g. "yaw_deg"
  double to_canonical;  ///< factor to ms (time) or mrad (angles)
};

std::optional<Column> known_column(std::string_view name) {
  constexpr double kMradPerDeg = 1000.0 * std::numbers::pi / 180.0;
  struct Known {
    std::string_view name;
    Quantity quantity;
    double factor;
  };
  static constexpr std::array<Known, 8> kKnown{{
      {"time_s", Quantity::time, 1000.0},
      {"time_ms", Quantity::time, 1.0},
      {"pitch_rad", Quantity::pitch, 1000.0},
      {"pitch_mrad", Quantity::pitch, 1.0},
      {"pitch_deg", Quantity::pitch, kMradPerDeg},
      {"yaw_rad", Quantity::yaw, 1000.0},
      {"yaw_mrad", Quantity::yaw, 1.0},
      {"yaw_deg", Quantity::yaw, kMradPerDeg},
  }};
  for (const Known& k : kKnown) {
    if (k.name == name) return Column{k.quantity, std::string(name), k.factor};
  }
  return std::nullopt;
}

/// The header spellings known_column accepts, for "did you mean".
std::vector<std::string> known_column_names() {
  return {"time_s", "time_ms", "pitch_rad", "pitch_mrad", "pitch_deg", "yaw_rad", "yaw_mrad", "yaw_deg"};
}

const char* quantity_name(Quantity q) {
  switch (q) {
    case Quantity::time: return "time";
    case Quantity::pitch: return "pitch";
    case Quantity::yaw: return "yaw";
  }
  return "?";
}

std::vector<std::string_view> split_lines(std::string_view text) {
  std::vector<std::string_view> lines;
  while (!text.empty()) {
    const size_t nl = text.find('\n');
    std::string_view line = text.substr(0, nl);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);  // CRLF files
    lines.push_back(line);
    if (nl == std::string_view::npos) break;
    text.remove_prefix(nl + 1);
  }
  return lines;
}

/// The trimmed cells of a line without quotes into `cells` (reused from row to row: no
/// allocation a row).
void split_plain_cells(std::string_view line, char delimiter, std::vector<std::string_view>& cells) {
  cells.clear();
  for (;;) {
    const size_t at = line.find(delimiter);
    cells.push_back(trim(line.substr(0, at)));
    if (at == std::string_view::npos) break;
    line.remove_prefix(at + 1);
  }
}

/// The delimiter of a file, from its header line: ',' when the header has a comma outside
/// double quotes, else ';' when it has a semicolon, else a tab when it has one, else ','
/// (a one-column header, refused later for what it lacks). A comma wins so that the files
/// read before the dialects (tabs as spaces after the commas) read exactly as before.
char detect_delimiter(std::string_view header) {
  bool quoted = false;
  bool semicolon = false;
  bool tab = false;
  for (const char c : header) {
    if (c == '"') {
      quoted = !quoted;
    } else if (!quoted) {
      if (c == ',') return ',';
      semicolon = semicolon || c == ';';
      tab = tab || c == '\t';
    }
  }
  if (semicolon) return ';';
  return tab ? '\t' : ',';
}

const char* delimiter_name(char delimiter) {
  switch (delimiter) {
    case ';': return "';'";
    case '\t': return "a tab";
    default: return "','";
  }
}

/// A comment line as a spreadsheet saves it: in one quoted cell (`"# note: a, b",,`), or
/// padded with the empty cells of the other columns (`# t_eog_ms: 0.0,,`). Returns the line
/// as it was typed ("# note: a, b", "# t_eog_ms: 0.0"), or nullopt with `problem` set when a
/// quoted cell is not closed or has more than empty cells after it. `delimiters` are the
/// padding characters (the file's delimiter; all three when the dialect is not known yet).
std::optional<std::string> comment_text(std::string_view line, std::string_view delimiters, std::string* problem) {
  const auto is_padding = [&](char c) { return is_space(c) || delimiters.find(c) != std::string_view::npos; };
  line = trim(line);
  if (!line.starts_with('"')) {
    while (!line.empty() && is_padding(line.back())) line.remove_suffix(1);
    return std::string(line);
  }
  std::string text;
  size_t i = 1;
  for (; i < line.size(); ++i) {
    if (line[i] != '"') {
      text += line[i];
    } else if (i + 1 < line.size() && line[i + 1] == '"') {
      text += '"';
      ++i;
    } else {
      break;
    }
  }
  if (i >= line.size()) {
    if (problem) *problem = "the quoted comment cell is not closed: end it with '\"'";
    return std::nullopt;
  }
  for (++i; i < line.size(); ++i) {
    if (!is_padding(line[i])) {
      if (problem) *problem = "a comment line has cells after its quoted text: leave the other cells of the row empty";
      return std::nullopt;
    }
  }
  return text;
}

/// A comment or metadata line: '#' first, or a quoted cell starting with '#'.
bool is_comment_line(std::string_view line) {
  line = trim(line);
  return line.starts_with('#') || line.starts_with("\"#");
}

/// Only spaces and delimiters: an empty spreadsheet row.
bool is_empty_row(std::string_view line, char delimiter) {
  return std::all_of(line.begin(), line.end(), [delimiter](char c) { return c == delimiter || is_space(c); });
}

bool is_snake_case(std::string_view key) {
  if (key.empty() || key.front() < 'a' || key.front() > 'z') return false;
  return std::all_of(key.begin(), key.end(),
                     [](char c) { return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'; });
}

class Parser {
 public:
  Parser(std::string_view text, std::string source, const ReadOptions& options)
      : source_(std::move(source)), options_(options) {
    // A UTF-8 byte-order mark (spreadsheet exports) is not part of the first line.
    if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
    lines_ = split_lines(text);
    // The header line, the first that is not a comment, says how cells are separated.
    const auto header = std::find_if(lines_.begin(), lines_.end(), [](std::string_view l) { return !is_comment_line(l); });
    if (header != lines_.end()) delimiter_ = detect_delimiter(*header);
    // Trailing blank lines (and a spreadsheet's empty rows) are harmless; anywhere else a
    // blank line is suspicious.
    while (!lines_.empty() && is_empty_row(lines_.back(), delimiter_)) lines_.pop_back();
    record_.source = source_;
    record_.delimiter = delimiter_;
  }

  LeverRecord run() {
    if (lines_.empty()) fail(1, 1, "empty file");
    size_t i = 0;
    for (; i < lines_.size() && is_comment_line(lines_[i]); ++i) read_metadata(line_number(i), lines_[i]);
    if (i == lines_.size()) fail(line_number(i - 1), 1, "no header line after the metadata");
    read_header(line_number(i), lines_[i]);
    const int header_line = line_number(i);
    if (i + 1 == lines_.size()) fail(header_line, 1, "no data rows after header");
    reserve_channels(std::min(lines_.size() - i - 1, options_.max_samples_per_channel));
    for (++i; i < lines_.size(); ++i) read_row(line_number(i), lines_[i]);
    if (record_.pitch.time_ms.empty() && record_.yaw.time_ms.empty()) {
      fail(header_line, 1,
           record_.dropped_before_eog > 0 ? "no samples at or after t_eog (all were dropped)"
                                          : "no samples (every angle cell is empty)");
    }
    record_.decimal_mark = mark_ == 0 ? '.' : mark_;
    return std::move(record_);
  }

 private:
  static int line_number(size_t index) { return static_cast<int>(index) + 1; }

  [[noreturn]] void fail(int line, int column, const std::string& problem) const {
    throw InputError(source_, line, column, problem);
  }

  void read_metadata(int line, std::string_view raw) {
    if (is_blank(raw)) fail(line, 1, "blank line (only allowed at the end of the file)");
    std::string problem;
    const std::optional<std::string> typed = comment_text(raw, std::string_view(&delimiter_, 1), &problem);
    if (!typed) fail(line, 1, problem);
    const std::string_view text = *typed;
    if (!trim(text).starts_with('#')) fail(line, 1, "a quoted comment cell must start with '#'");
    std::string_view body = trim(trim(text).substr(1));
    const size_t colon = body.find(':');
    if (colon == std::string_view::npos)
      fail(line, 1, "metadata line must be '# key: value' (no ':' found)");
    const std::string key(trim(body.substr(0, colon)));
    const std::string value(trim(body.substr(colon + 1)));
    if (!is_snake_case(key)) fail(line, 1, fmt::format("metadata key {} is not lower snake case", quote_input(key)));
    if (!seen_keys_.insert(key).second) fail(line, 1, fmt::format("duplicate metadata key {}", quote_input(key)));
    record_.metadata.emplace_back(key, value);
    if (key == "flight") {
      record_.flight = value;
    } else if (key == "rocket") {
      record_.rocket_ref = value;
    } else if (key == "t_eog_ms") {
      const std::optional<double> t = number(line, 1, value);
      if (!t) fail(line, 1, fmt::format("t_eog_ms is not a number ({})", quote_input(value)));
      if (!std::isfinite(*t)) fail(line, 1, fmt::format("t_eog_ms must be finite (got {}): NaN/inf not allowed", quote_input(value)));
      record_.t_eog_ms = *t;
    } else if (key != "note") {
      record_.unknown_keys.push_back(key);
    }
  }

  /// What an unknown header cell was probably meant to be, as "; ..." (or "").
  std::string column_hint(std::string_view name) const {
    for (const char other : {',', ';', '\t'}) {
      if (other != delimiter_ && name.find(other) != std::string_view::npos) {
        return fmt::format(": the header is split at {} (its first delimiter); separate every column with {}",
                           delimiter_name(delimiter_), delimiter_name(delimiter_));
      }
    }
    if (name.find(' ') != std::string_view::npos) {
      std::vector<std::string_view> words;
      split_plain_cells(name, ' ', words);
      const bool all_known = std::all_of(words.begin(), words.end(), [](std::string_view w) {
        return w.empty() || known_column(w).has_value();
      });
      if (all_known) return ": the columns are separated by spaces; separate them with ','";
    }
    if (const std::optional<std::string> near = nearest_word(name, known_column_names()))
      return fmt::format("; did you mean '{}'?", *near);
    return {};
  }

  void read_header(int line, std::string_view text) {
    if (is_blank(text)) fail(line, 1, "blank line (only allowed at the end of the file)");
    split_cells(line, text);
    const std::vector<std::string_view>& cells = cells_;
    for (size_t c = 0; c < cells.size(); ++c) {
      const int column = static_cast<int>(c) + 1;
      const std::string_view name = cells[c];
      if (name.empty()) {
        fail(line, column,
             fmt::format("empty column name in header: delete column {} (and its cells) or name it", column));
      }
      std::optional<Column> known = known_column(name);
      if (!known) {
        if (name == "time" || name == "pitch" || name == "yaw")
          fail(line, column, fmt::format("column {} has no unit suffix (expected {})", quote_input(name), kExpectedColumns));
        fail(line, column,
             fmt::format("unknown column {} (expected {}){}", quote_input(name), kExpectedColumns, column_hint(name)));
      }
      for (const Column& seen : columns_) {
        if (seen.quantity == known->quantity)
          fail(line, column, fmt::format("two {} columns ({} and {})", quantity_name(seen.quantity), quote_input(seen.name), quote_input(name)));
      }
      columns_.push_back(*known);
    }
    const auto has = [&](Quantity q) {
      return std::any_of(columns_.begin(), columns_.end(), [q](const Column& c) { return c.quantity == q; });
    };
    if (!has(Quantity::time)) fail(line, 1, "no time column (expected time_s or time_ms)");
    if (!has(Quantity::pitch) && !has(Quantity::yaw))
      fail(line, 1, "no angle column (expected pitch_rad|pitch_mrad|pitch_deg and/or yaw_rad|yaw_mrad|yaw_deg)");
  }

  /// The cells of a line into cells_: split at the delimiter, each trimmed; a cell in double
  /// quotes is the text between them (the delimiter may appear inside).
  void split_cells(int line, std::string_view text) {
    if (text.find('"') == std::string_view::npos) {
      split_plain_cells(text, delimiter_, cells_);
      return;
    }
    cells_.clear();
    const auto skip_spaces = [&](size_t pos) {
      while (pos < text.size() && text[pos] != delimiter_ && is_space(text[pos])) ++pos;
      return pos;
    };
    for (size_t pos = 0;;) {
      const int column = static_cast<int>(cells_.size()) + 1;
      const size_t start = skip_spaces(pos);
      if (start < text.size() && text[start] == '"') {
        size_t close = start + 1;
        while (close < text.size() && !(text[close] == '"' && (close + 1 == text.size() || text[close + 1] != '"')))
          close += text[close] == '"' ? 2 : 1;
        if (close >= text.size()) fail(line, column, "the quoted cell is not closed: end it with '\"'");
        cells_.push_back(trim(text.substr(start + 1, close - start - 1)));
        pos = skip_spaces(close + 1);
        if (pos < text.size() && text[pos] != delimiter_) {
          fail(line, column,
               fmt::format("text after the closing quote of cell {}: put the whole cell in the quotes", column));
        }
      } else {
        pos = text.find(delimiter_, pos);
        cells_.push_back(trim(text.substr(start, pos == std::string_view::npos ? pos : pos - start)));
      }
      if (pos >= text.size()) break;
      ++pos;  // past the delimiter
    }
  }

  /// A number cell or metadata value, nullopt when it is not a number. A decimal comma is
  /// read where it cannot be the delimiter (';' and tab files, quoted cells), and the file
  /// keeps one decimal mark throughout: the first number with a mark fixes it.
  std::optional<double> number(int line, int column, std::string_view cell, bool* out_of_range = nullptr) {
    // One pass over the (short) cell: cheaper than a library search call per mark.
    bool has_point = false;
    bool has_comma = false;
    for (const char c : cell) {
      has_point = has_point || c == '.';
      has_comma = has_comma || c == ',';
    }
    if (!has_point && !has_comma) return parse_number(cell, out_of_range);
    const char mark = has_comma ? ',' : '.';
    if (has_point && has_comma) {
      fail(line, column,
           fmt::format("{} has both a decimal point and a comma: write the number without a thousands separator",
                       quote_input(cell)));
    }
    const bool comma = mark == ',';
    if (mark_ == 0) {
      mark_ = mark;
      mark_line_ = line;
      mark_column_ = column;
    } else if (mark != mark_) [[unlikely]] {
      fail(line, column,
           fmt::format("{} has a decimal {} but line {} column {} has a decimal {}: use one decimal mark in the whole "
                       "file",
                       quote_input(cell), comma ? "comma" : "point", mark_line_, mark_column_,
                       mark_ == ',' ? "comma" : "point"));
    }
    return comma ? parse_decimal_comma(cell, out_of_range) : parse_number(cell, out_of_range);
  }

  /// A cell's value in canonical units (ms or mrad), or nullopt when the cell is empty.
  std::optional<double> read_cell(int line, int column, const Column& col, std::string_view cell) {
    if (cell.empty()) return std::nullopt;
    bool out_of_range = false;
    const std::optional<double> raw = number(line, column, cell, &out_of_range);
    if (out_of_range) fail(line, column, fmt::format("value {} in column {} is out of range", quote_input(cell), col.name));
    if (!raw) fail(line, column, fmt::format("non-numeric value {} in column {}", quote_input(cell), col.name));
    if (!std::isfinite(*raw)) fail(line, column, fmt::format("NaN/inf not allowed (got {} in column {})", quote_input(cell), col.name));
    const double value = *raw * col.to_canonical;
    if (!std::isfinite(value))
      fail(line, column, fmt::format("value {} in column {} is out of range after unit conversion", quote_input(cell), col.name));
    return value;
  }

  void read_row(int line, std::string_view text) {
    if (is_blank(text)) fail(line, 1, "blank line (only allowed at the end of the file)");
    if (is_comment_line(text))
      fail(line, 1, "metadata line after the header (metadata must come before the header)");
    if (delimiter_ != ',' && is_empty_row(text, delimiter_))
      fail(line, 1, "empty row (only allowed at the end of the file): delete it");
    split_cells(line, text);
    const std::vector<std::string_view>& cells = cells_;
    if (cells.size() != columns_.size()) {
      const int column = static_cast<int>(std::min(cells.size(), columns_.size())) + 1;
      // A comma file with more cells than columns is most often one written with decimal commas.
      const std::string_view hint = delimiter_ == ',' && cells.size() > columns_.size()
                                        ? "; decimal commas? write decimal points, or separate the columns with ';'"
                                        : "";
      fail(line, column,
           fmt::format("wrong number of cells: {} (the header has {}){}", cells.size(), columns_.size(), hint));
    }
    std::optional<double> time_ms;
    int time_column = 0;
    std::optional<double> pitch_mrad;
    std::optional<double> yaw_mrad;
    for (size_t c = 0; c < cells.size(); ++c) {
      const int column = static_cast<int>(c) + 1;
      const std::optional<double> v = read_cell(line, column, columns_[c], cells[c]);
      switch (columns_[c].quantity) {
        case Quantity::time:
          time_ms = v;
          time_column = column;
          break;
        case Quantity::pitch: pitch_mrad = v; break;
        case Quantity::yaw: yaw_mrad = v; break;
      }
    }
    if (!time_ms) fail(line, time_column, "a row with no time (the time cell is empty)");
    if (previous_time_ms_ && !(*time_ms > *previous_time_ms_) && !options_.keep_unordered_times) {
      fail(line, time_column,
           fmt::format("time {} ms is not after previous {} ms (times must be strictly increasing)", exact(*time_ms),
                       exact(*previous_time_ms_)));
    }
    previous_time_ms_ = time_ms;
    const int samples = (pitch_mrad ? 1 : 0) + (yaw_mrad ? 1 : 0);
    if (samples == 0) return;  // allowed: a row may carry no sample
    if (*time_ms < record_.t_eog_ms) {
      if (options_.drop_before_eog) {
        record_.dropped_before_eog += samples;
        return;
      }
      fail(line, time_column,
           fmt::format("sample at {} ms is before t_eog {} ms (not free flight; such samples "
                       "must be dropped)",
                       exact(*time_ms), exact(record_.t_eog_ms)));
    }
    if (pitch_mrad) add(record_.pitch, *time_ms, *pitch_mrad, line, "pitch");
    if (yaw_mrad) add(record_.yaw, *time_ms, *yaw_mrad, line, "yaw");
  }

  /// At most one sample per row and channel: room for all of them at once, for the
  /// channels the header has (the vectors would otherwise grow a dozen times for 50 rows).
  void reserve_channels(std::size_t rows) {
    for (const Column& c : columns_) {
      if (c.quantity == Quantity::time) continue;
      Channel* channel = c.quantity == Quantity::pitch ? &record_.pitch : &record_.yaw;
      channel->time_ms.reserve(rows);
      channel->value_mrad.reserve(rows);
      channel->line.reserve(rows);
    }
  }

  void add(Channel& channel, double time_ms, double value_mrad, int line, const char* name) const {
    if (channel.time_ms.size() >= options_.max_samples_per_channel) {
      fail(line, 1, fmt::format("more than {} {} samples (the limit per channel, which a larger sample limit raises)",
                                options_.max_samples_per_channel, name));
    }
    channel.time_ms.push_back(time_ms);
    channel.value_mrad.push_back(value_mrad);
    channel.line.push_back(line);
  }

  std::string source_;
  ReadOptions options_;
  std::vector<std::string_view> lines_;
  std::vector<Column> columns_;
  std::vector<std::string_view> cells_;
  std::set<std::string> seen_keys_;
  std::optional<double> previous_time_ms_;
  char delimiter_ = ',';
  char mark_ = 0;  ///< the file's decimal mark, once a number has shown it
  int mark_line_ = 0;
  int mark_column_ = 0;
  LeverRecord record_;
};

/// Metadata values cannot span lines. A lone '\r' is kept: the reader keeps it too (only a
/// line's final '\r' is a CRLF ending), so a value read from a file is written back unchanged.
std::string one_line(std::string value) {
  std::replace(value.begin(), value.end(), '\n', ' ');
  return value;
}

/// The record's metadata in file order, with the known keys taken from the record's fields
/// (the caller may have changed them) and appended when the metadata list lacks them.
std::vector<std::pair<std::string, std::string>> metadata_to_write(const LeverRecord& r) {
  std::vector<std::pair<std::string, std::string>> out;
  bool wrote_flight = false;
  bool wrote_rocket = false;
  bool wrote_t_eog = false;
  for (const auto& [key, value] : r.metadata) {
    if (key == "flight") {
      if (wrote_flight) continue;
      out.emplace_back(key, r.flight);
      wrote_flight = true;
    } else if (key == "rocket") {
      if (wrote_rocket) continue;
      out.emplace_back(key, r.rocket_ref);
      wrote_rocket = true;
    } else if (key == "t_eog_ms") {
      if (wrote_t_eog) continue;
      out.emplace_back(key, exact(r.t_eog_ms));
      wrote_t_eog = true;
    } else {
      out.emplace_back(key, value);
    }
  }
  if (!wrote_flight && !r.flight.empty()) out.emplace_back("flight", r.flight);
  if (!wrote_rocket && !r.rocket_ref.empty()) out.emplace_back("rocket", r.rocket_ref);
  if (!wrote_t_eog) out.emplace_back("t_eog_ms", exact(r.t_eog_ms));
  return out;
}

struct Row {
  std::optional<double> pitch_mrad;
  std::optional<double> yaw_mrad;
};

std::map<double, Row> merge_channels(const LeverRecord& r) {
  std::map<double, Row> rows;
  auto merge = [&](const Channel& ch, std::optional<double> Row::*slot, const char* name) {
    if (ch.time_ms.size() != ch.value_mrad.size())
      throw std::invalid_argument(fmt::format("write_lever_csv: {} channel has unequal time and value counts", name));
    for (size_t i = 0; i < ch.time_ms.size(); ++i) {
      std::optional<double>& cell = rows[ch.time_ms[i]].*slot;
      if (cell) throw std::invalid_argument(fmt::format("write_lever_csv: two {} samples at {} ms", name, ch.time_ms[i]));
      cell = ch.value_mrad[i];
    }
  };
  merge(r.pitch, &Row::pitch_mrad, "pitch");
  merge(r.yaw, &Row::yaw_mrad, "yaw");
  return rows;
}

/// 6 decimals (1 ns) as documented, unless rounding would merge two instants or move one
/// across t_eog; then every time is written exactly so that the file still reads back.
bool six_decimals_keep_order(const std::map<double, Row>& rows, double t_eog_ms) {
  std::optional<double> previous;
  for (const auto& [time_ms, unused] : rows) {
    const std::optional<double> rounded = parse_number(fmt::format("{:.6f}", time_ms));
    if (!rounded || (previous && !(*rounded > *previous))) return false;
    if ((time_ms < t_eog_ms) != (*rounded < t_eog_ms)) return false;
    previous = rounded;
  }
  return true;
}

}  // namespace

namespace {
[[noreturn]] void too_large(const std::string& name, std::uintmax_t bytes, const ReadOptions& options) {
  throw InputError(name, 0, 0,
                   fmt::format("file of {} bytes exceeds the limit of {} bytes ({} bytes per sample for at most {} "
                               "samples per channel; a larger sample limit raises it)",
                               bytes, options.max_file_bytes(), kMaxFileBytesPerSample,
                               options.max_samples_per_channel));
}
}  // namespace

LeverRecord parse_lever_csv(std::string_view text, const std::string& source, const ReadOptions& options) {
  if (text.size() > options.max_file_bytes()) too_large(source, text.size(), options);
  return Parser(text, source, options).run();
}

std::string peek_metadata(std::string_view text, std::string_view key) {
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  for (std::string_view raw : split_lines(text)) {
    if (is_blank(raw)) continue;
    if (!is_comment_line(raw)) break;
    const std::optional<std::string> typed = comment_text(raw, ",;\t", nullptr);
    if (!typed) continue;
    std::string_view line = trim(*typed);
    if (!line.starts_with('#')) continue;
    line = trim(line.substr(1));
    const auto colon = line.find(':');
    if (colon != std::string_view::npos && trim(line.substr(0, colon)) == key) return std::string(trim(line.substr(colon + 1)));
  }
  return {};
}


LeverRecord read_lever_csv(const std::filesystem::path& path, const ReadOptions& options) {
  const std::string name = path.string();
  // The size before the contents: a huge file is refused before memory is spent on it.
  const std::string text =
      read_input_file(path, name, [&](std::uintmax_t size) {
        if (size > options.max_file_bytes()) too_large(name, size, options);
      });
  return parse_lever_csv(text, name, options);
}

void write_lever_csv(std::ostream& out, const LeverRecord& record) {
  for (const auto& [key, value] : metadata_to_write(record)) {
    if (!is_snake_case(key))
      throw std::invalid_argument(fmt::format("write_lever_csv: metadata key '{}' is not lower snake case", key));
    const std::string line = "# " + key + ": " + one_line(value);
    if (trim(line).ends_with(',')) {
      // Written as is, the reader would take the trailing commas for a spreadsheet's padding.
      std::string quoted = "\"";
      for (const char c : line) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
      out << quoted << "\"\n";
    } else {
      out << line << '\n';
    }
  }
  out << "time_ms,pitch_mrad,yaw_mrad\n";
  const std::map<double, Row> rows = merge_channels(record);
  const bool rounded_times = six_decimals_keep_order(rows, record.t_eog_ms);
  auto angle = [](const std::optional<double>& v) { return v ? fmt::format("{:.6f}", *v) : std::string(); };
  for (const auto& [time_ms, row] : rows) {
    const std::string time = rounded_times ? fmt::format("{:.6f}", time_ms) : exact(time_ms);
    out << time << ',' << angle(row.pitch_mrad) << ',' << angle(row.yaw_mrad) << '\n';
  }
}

}  // namespace lever
