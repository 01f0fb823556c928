#pragma once
// The data-quality checks that need a fit (docs/quality.md): a channel's noise level no
// optical lever has (the "angles in degrees under a _mrad header" criterion, quality.hpp's
// check_noise_level), a channel whose sign the other contradicts (the record fits decisively
// better with it inverted) and a rocket spin the record contradicts (it fits decisively better
// with another spin: the spin in Hz, a rocket file of another rocket). Each is a QualityFinding,
// kept and flagged: the answer changes if the finding is right, the fit does not.

#include <optional>
#include <string>
#include <vector>

#include "lever/estimation/fit.hpp"
#include "lever/estimation/mallaunch.hpp"
#include "lever/io/quality.hpp"
#include "lever/model/rocket.hpp"
#include "lever/model/two_body.hpp"

namespace lever {

struct PlausibilityLimits {
  /// -2 log likelihood ratio, N ln(RSS / RSS'), above which the inverted channel fits
  /// "decisively" better (no extra parameter: 10 is decisive on Jeffreys' scale, a likelihood
  /// ratio of 150).
  double sign_decisive = 10.0;
  /// The same for another spin (8 candidate factors, the best refined): 25 keeps the chance of
  /// a false alarm below 1e-5 per record for one extra parameter and 8 tries.
  double spin_decisive = 25.0;
  /// A fitted spin within this factor of the rocket file's is not a contradiction (a spin
  /// known to 50% changes C by far less than its sigma).
  double spin_factor = 1.5;
  bool check_spin = true;
};

/// The three fit-based checks on the samples a fit takes (all six parameters free, a weighted
/// linear least-squares solve per candidate). `noise_mrad`: the channels' noise sigmas when
/// known (the fit's); <= 0 estimates them here from the residuals.
std::vector<QualityFinding> fit_plausibility(const TwoBodyModel& model, const FitSamples& samples,
                                             double pitch_noise_mrad = 0.0, double yaw_noise_mrad = 0.0,
                                             const QualityLimits& quality = {}, const PlausibilityLimits& limits = {});

/// Everything the views show of a record's quality: the findings of check_record and
/// fit_plausibility, the samples the handling left out, and the headline (the total transverse
/// rate at EOG) with every sample as given and after the handling when one was applied.
struct DataQuality {
  std::vector<QualityFinding> findings;
  int excluded = 0;
  bool handled() const { return excluded > 0; }
  std::optional<RateVector> before, after;  ///< set when handled (before: when the record as given fits)
  std::string before_note;                  ///< why `before` is absent when handled
  /// Whether any finding is of `kind`.
  bool has(QualityKind kind) const;
};

/// The record as given, time-sorted (stably; equal tags kept): what "before the handling" fits.
LeverRecord record_as_given(const LeverRecord& record);

}  // namespace lever
