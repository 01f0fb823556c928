#pragma once
// Optical-lever samples, "lever-csv v1" (formats.md section 1): reading with strict
// validation, and writing. Values are converted on load to milliseconds and milliradians.

#include <filesystem>
#include <iosfwd>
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
};

struct ReadOptions {
  bool drop_before_eog = false;  ///< drop (and count) samples before t_eog instead of rejecting
};

/// Parse lever-csv v1 text. Throws InputError(source, line, column, problem) on any
/// malformed input: empty file, no header, unknown or unit-less column, two time
/// columns, no angle column, non-numeric / NaN / inf cell, wrong cell count,
/// non-increasing time, a sample before t_eog (unless dropped), no samples.
LeverRecord parse_lever_csv(std::string_view text, const std::string& source,
                            const ReadOptions& options = {});

/// The value of metadata key `key` in the leading `# key: value` lines of lever-csv text, read
/// leniently (blank lines skipped, the first other line ends the metadata, nothing rejected),
/// "" when absent: what a file names even when it does not parse (batch's settings, its
/// `rocket` column).
std::string peek_metadata(std::string_view text, std::string_view key);

/// Read a file (InputError when unreadable) and parse it.
LeverRecord read_lever_csv(const std::filesystem::path& path, const ReadOptions& options = {});

/// Write lever-csv v1: metadata lines, header `time_ms,pitch_mrad,yaw_mrad`, rows on the
/// union of the two channels' instants with empty cells where a channel has no sample.
/// Times with 6 decimals (ns), angles with 6 decimals (nrad) so that a round trip is exact
/// to well below any noise level.
void write_lever_csv(std::ostream& out, const LeverRecord& record);

}  // namespace lever
