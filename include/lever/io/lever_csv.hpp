#pragma once
// Optical-lever samples, "lever-csv v1" (formats.md section 1): reading with strict
// validation, and writing. Values are converted on load to milliseconds and milliradians.

#include <cstddef>
#include <filesystem>
#include <iosfwd>
#include <limits>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace lever {

/// One channel's samples (missing cells left out), in file order.
struct Channel {
  std::vector<double> time_ms;   ///< on the file's clock
  std::vector<double> value_mrad;
  std::vector<int> line;         ///< 1-based source line of each sample
};

struct LeverRecord {
  std::string source;  ///< file name used in messages
  /// All metadata lines, in file order (known and unknown keys).
  std::vector<std::pair<std::string, std::string>> metadata;
  std::vector<std::string> unknown_keys;  ///< reported, never an error
  std::string flight;      ///< `# flight:` (empty when absent)
  std::string rocket_ref;  ///< `# rocket:` (empty when absent)
  double t_eog_ms = 0.0;   ///< `# t_eog_ms:` (default 0)
  Channel pitch;           ///< Theta_n
  Channel yaw;             ///< Psi_n
  int dropped_before_eog = 0;  ///< samples dropped by ReadOptions::drop_before_eog
  char delimiter = ',';    ///< the file's cell delimiter: ',', ';' or '\t' (from its header line)
  char decimal_mark = '.';  ///< the file's decimal mark: '.' or ',' ('.' when no number has one)
};

/// Default limit on the samples of one channel (docs/fitting.md, "Input size limits"): 200,000
/// is 20 s at 10 kHz, ten times the longest record of the next campaign, and fits (report
/// included) in about 100 MB (docs/performance.md).
inline constexpr std::size_t kDefaultMaxSamplesPerChannel = 200000;
/// File bytes allowed per permitted sample: a row with a time and two angles at full double
/// precision is at most ~75 bytes; the rest is room for comments and metadata.
inline constexpr std::size_t kMaxFileBytesPerSample = 160;

struct ReadOptions {
  bool drop_before_eog = false;  ///< drop (and count) samples before t_eog instead of rejecting
  /// Keep a row whose time is not after the previous row's instead of rejecting the file: the
  /// data-quality checks (quality.hpp) report it and leave the samples concerned out.
  bool keep_unordered_times = false;
  /// Refuse a record with more samples than this in either channel (checked while parsing, and
  /// the file size, kMaxFileBytesPerSample per sample, before anything is read).
  std::size_t max_samples_per_channel = kDefaultMaxSamplesPerChannel;
  std::size_t max_file_bytes() const {  // saturating: a huge limit must not wrap to a small one
    const std::size_t most = std::numeric_limits<std::size_t>::max();
    return max_samples_per_channel > most / kMaxFileBytesPerSample ? most
                                                                   : max_samples_per_channel * kMaxFileBytesPerSample;
  }
};

/// Parse lever-csv v1 text, in any of the dialects of docs/formats.md (delimiter ',', ';' or
/// tab from the header line; decimal point or comma, one per file; quoted cells; comment
/// lines padded with delimiters or quoted). Throws InputError(source, line, column, problem)
/// on any malformed input: empty file, no header, unknown or unit-less column, two time
/// columns, no angle column, non-numeric / NaN / inf cell, two decimal marks, wrong cell
/// count, non-increasing time, a sample before t_eog (unless dropped), no samples, more
/// samples per channel than options.max_samples_per_channel or more bytes than
/// max_file_bytes(). Where the fix is a known edit, the problem ends with it.
LeverRecord parse_lever_csv(std::string_view text, const std::string& source,
                            const ReadOptions& options = {});

/// The value of metadata key `key` in the leading `# key: value` lines of lever-csv text, read
/// leniently (blank lines skipped, the first other line ends the metadata, nothing rejected),
/// "" when absent (a spreadsheet's padding or quotes taken off as parse_lever_csv does): what
/// a file names even when it does not parse (batch's settings, its
/// `rocket` column).
std::string peek_metadata(std::string_view text, std::string_view key);

/// Read a file (InputError when unreadable or larger than options.max_file_bytes(), which is
/// checked before any memory is spent on it) and parse it.
LeverRecord read_lever_csv(const std::filesystem::path& path, const ReadOptions& options = {});

/// Write lever-csv v1 in the plain dialect (',' and decimal points): metadata lines (quoted
/// when a value ends in a comma, which a reader would take for padding), header
/// `time_ms,pitch_mrad,yaw_mrad`, rows on the
/// union of the two channels' instants with empty cells where a channel has no sample.
/// Times with 6 decimals (ns), angles with 6 decimals (nrad) so that a round trip is exact
/// to well below any noise level.
void write_lever_csv(std::ostream& out, const LeverRecord& record);

}  // namespace lever
