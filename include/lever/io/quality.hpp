#pragma once
// Data-quality checks of a lever record before any fit: what telemetry does to a record
// (duplicated and reversed time tags, gaps, held values, saturation, a quantisation grid) and
// the one plausibility criterion on a channel's noise level. Each finding says what it means
// and what it does to the fit; where the right handling is known (a held value or a clipped
// sample is not a measurement), handle_record applies it. Rules and thresholds, with the
// false-alarm rate measured on clean records: docs/quality.md.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "lever/io/lever_csv.hpp"

namespace lever {

enum class QualityKind {
  kDuplicateTime,      ///< two samples of a channel with the same time tag
  kReversedTime,       ///< a time tag before its predecessor's
  kGap,                ///< an interval far beyond the channel's own sampling
  kHeldValue,          ///< a run of identical values longer than chance allows
  kSaturation,         ///< samples piled on the channel's extreme value
  kQuantisation,       ///< every value on a grid of step q
  kNoiseLevel,         ///< a noise level no optical lever has (units?)
  kSignContradicted,   ///< the record fits decisively better with the channel inverted
  kSpinContradicted,   ///< the record fits decisively better with another spin rate
};

/// The JSON name of a kind ("duplicate_time", "held_value", ...).
std::string_view to_string(QualityKind kind);

/// One finding: what, where, what it means and what it does to the fit.
struct QualityFinding {
  QualityKind kind = QualityKind::kGap;
  std::string channel;   ///< "pitch", "yaw" or "both"
  double t_ms = 0.0;     ///< time of the first sample concerned (file clock)
  int n = 0;             ///< samples concerned
  std::string detail;    ///< one line: what was seen and what it likely means
  int excluded = 0;      ///< samples the handling leaves out of the fit (0: kept and flagged)
  /// The finding's effect on the fit, in words ("2 samples excluded: ...", "kept and flagged").
  std::string effect() const;
};

/// Thresholds of the record checks (docs/quality.md gives the false-alarm rate of each).
struct QualityLimits {
  /// A held run, a pile at an extreme or a gap is reported when its chance probability on the
  /// channel, (samples) x p^(k-1) with p the channel's own chance rate, is below this.
  double false_alarm = 1e-6;
  int min_held_run = 3;        ///< never a held run shorter than this
  int min_saturated = 3;       ///< never saturation with fewer samples at the extreme
  double min_gap_intervals = 3.0;  ///< never a gap shorter than this many median intervals
  /// A quantisation grid finer than this is the file's printing resolution, not telemetry.
  double min_quantum_mrad = 0.005;
  int min_quantised_samples = 20;
  /// The noise of an optical lever (1-sigma per sample): below the floor, angles are likely
  /// in degrees (or radians) under a `_mrad` header; above the ceiling, in urad or garbage.
  double noise_floor_mrad = 0.01;
  double noise_ceiling_mrad = 5.0;
};

/// A record's findings and the record with the known handlings applied.
struct RecordQuality {
  std::vector<QualityFinding> findings;  ///< channel order (pitch, yaw), then by check and time
  /// The record as the fit takes it (docs/quality.md, "Handling"): every sample of a held run
  /// but the first, every sample on a saturated extreme, the repeat of a repeated sample, and
  /// both samples of a duplicated (other value) or reversed time tag are left out; times are
  /// then strictly increasing.
  LeverRecord handled;
  int excluded = 0;  ///< samples left out, both channels
};

/// The record checks (everything but the noise level, which needs a fit, and the sign and
/// spin checks of estimation/plausibility.hpp). The record may hold unordered time tags
/// (ReadOptions::keep_unordered_times).
RecordQuality check_record(const LeverRecord& record, const QualityLimits& limits = {});

/// True when the record's samples are in strictly increasing time in both channels.
bool times_increasing(const LeverRecord& record);

/// The noise-level criterion (the "degrees under a _mrad header" warning is this check): a
/// finding when a channel's noise sigma (estimated by a fit) is outside
/// [noise_floor_mrad, noise_ceiling_mrad]. `n` is the channel's sample count.
std::optional<QualityFinding> check_noise_level(std::string_view channel, double noise_mrad, int n, double t_ms,
                                                const QualityLimits& limits = {});

/// A finding as the warning line every view prints ("data quality: yaw: ...").
std::string quality_warning(const QualityFinding& finding);

}  // namespace lever
