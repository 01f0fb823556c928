#pragma once
// The discrepancy workflow: fit the base two-body model, locate where model and
// data disagree, name the missing physical effect from the catalog of effects.hpp by
// nested-model tests and BIC in a forward selection, add it, and show the gap shrink.
// Its result's types are diagnosis.hpp's. Statistics and physics: docs/diagnose.md.

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "lever/model/effects.hpp"
#include "lever/estimation/extended_fit.hpp"
#include "lever/estimation/diagnosis.hpp"
#include "lever/estimation/fit.hpp"
#include "lever/model/rocket.hpp"

namespace lever {

DiagnoseResult diagnose(const Rocket& rocket, const FitSamples& samples, const DiagnoseOptions& options = {});

/// The typed entry for front ends (CLI, batch, Python): the record's data-quality checks and
/// their handling (quality.hpp), its samples after its t_eog diagnosed, then the fit-based checks
/// (plausibility.hpp) and, when the handling left samples out, the record as given diagnosed for
/// the headline before it. Throws InputError (naming record.source) for a rocket the model cannot use or
/// too few samples, FitError "SOURCE: fit failed: WHY" when a fit fails.
DiagnoseResult diagnose_flight(const LeverRecord& record, const Rocket& rocket, const DiagnoseOptions& options = {});

/// Residual diagnostics of a fit; `noise_mrad` > 0 overrides the fit's own sigma estimate.
ResidualDiagnostics diagnose_residuals(const Rocket& rocket, const FitSamples& samples, const ExtendedFit& fit,
                                       double noise_mrad = 0.0);

/// The verdict's residual tests on a fit (docs/diagnose.md §V), for diagnose and for tests.
std::vector<ResidualCheck> residual_checks(const FitSamples& samples, const ExtendedFit& fit,
                                           const ResidualDiagnostics& diagnostics, const DiagnoseOptions& options);

/// Isolated samples beyond the outlier limit of §12 (robust sigma, Bonferroni over samples).
std::vector<OutlierSample> find_outliers(const FitSamples& samples, const ExtendedFit& fit, double level,
                                         double noise_mrad = 0.0);

}  // namespace lever
