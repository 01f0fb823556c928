// The numeric fuzzer of issue 14 item 4: every input becomes a VALID record (numeric_case.hpp)
// that runs through fit_flight and the report views, as `lever-fit FILE [--method both] --json`
// does. The outcome must be either a clean refusal (the library's typed errors) or finite
// numbers whose covariances are consistent (symmetric, positive semi-definite, sigma the
// square root of the diagonal, zero rows for fixed parameters), and running the same case
// twice must give the same bytes. Anything else aborts: a finding.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <Eigen/Eigenvalues>

#include "lever/errors.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/flight.hpp"
#include "lever/report/report.hpp"
#include "numeric_case.hpp"

namespace {

using fuzzcase::finding;

/// The claims every reported covariance must satisfy; `name` says which one failed.
void check_covariance(const char* name, const lever::Params& value, const lever::Params& sigma,
                      const lever::Matrix6& cov, const std::array<bool, lever::kNumParams>& fixed) {
  fuzzcase::check_symmetric_bounded(name, cov);
  for (int a = 0; a < lever::kNumParams; ++a) {
    if (!std::isfinite(value(a)) || !std::isfinite(sigma(a))) finding(std::string(name) + ": estimate or sigma not finite");
    if (std::abs(sigma(a) - std::sqrt(cov(a, a))) > 1e-12 * sigma(a) + 1e-300) {
      finding(std::string(name) + ": sigma is not the square root of the covariance diagonal");
    }
    if (fixed[static_cast<size_t>(a)] && (sigma(a) != 0.0 || cov.row(a).norm() != 0.0)) {
      finding(std::string(name) + ": a fixed parameter has a nonzero sigma or covariance");
    }
  }
  // Positive semi-definite, checked on the correlation matrix so that the parameters' very
  // different scales (mrad vs mrad/s) do not hide a negative direction.
  lever::Params d = lever::Params::Zero();
  for (int a = 0; a < lever::kNumParams; ++a) d(a) = cov(a, a) > 0.0 ? 1.0 / std::sqrt(cov(a, a)) : 0.0;
  const lever::Matrix6 corr = d.asDiagonal() * cov * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<lever::Matrix6> eig(0.5 * (corr + corr.transpose()), Eigen::EigenvaluesOnly);
  if (eig.eigenvalues().minCoeff() < -1e-8) {
    finding(std::string(name) + ": covariance not positive semi-definite (correlation eigenvalue " +
            std::to_string(eig.eigenvalues().minCoeff()) + ")");
  }
}

/// One run of the case through the typed core every front end calls (report/flight.hpp):
/// the report's JSON, table and residual CSV.
std::string run(const fuzzcase::Case& c) {
  lever::FlightOptions options;
  options.fit = c.options;
  options.method = c.method;
  options.t_max_ms = c.t_max_ms;
  const lever::Report report = lever::fit_flight(c.record, lever::rocket_preset(c.rocket), c.rocket, options);
  if (const auto& lsq = report.least_squares) {
    check_covariance("least squares (headline)", lsq->value, lsq->sigma, lsq->covariance, lsq->fixed);
    check_covariance("least squares (white)", lsq->value, lsq->sigma_white, lsq->cov_white, lsq->fixed);
    if (!std::isfinite(lsq->chi2) || !std::isfinite(lsq->condition_number)) finding("chi2 or condition not finite");
  }
  if (const auto& gr = report.graphical) check_covariance("graphical", gr->value, gr->sigma, gr->covariance, gr->fixed);
  const lever::Mallaunch& m = report.mallaunch();
  if (!std::isfinite(m.magnitude_mrad_s) || !std::isfinite(m.sigma_mrad_s)) finding("mallaunch not finite");
  return lever::to_json(report).dump(1) + lever::format_table(report) + lever::residuals_csv(report);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzzcase::g_target = "fuzz_fit_numbers";
  return fuzzcase::run_twice(data, size, 160, run);
}
