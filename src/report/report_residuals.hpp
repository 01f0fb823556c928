#pragma once
// Residuals of a parameter set (private to src/report): the graphical method keeps none, so
// the table, the JSON and the residual CSV compute them from the model with these.

#include <vector>

#include "lever/estimation/fit.hpp"
#include "lever/model/two_body.hpp"

namespace lever::detail {

/// Data minus model for a parameter set, per channel.
void residuals_of(const TwoBodyModel& model, const FitSamples& s, const Params& value, std::vector<double>& rp,
                  std::vector<double>& ry);

}  // namespace lever::detail
