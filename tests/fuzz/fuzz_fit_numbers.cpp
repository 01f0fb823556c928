// The numeric fuzzer of issue 14 item 4: every input becomes a VALID record (numeric_case.hpp)
// that runs through the whole fit and report, as `lever-fit FILE [--method both] --json`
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
#include "lever/estimation/fit.hpp"
#include "lever/estimation/graphical.hpp"
#include "lever/model/rocket.hpp"
#include "lever/report/report.hpp"
#include "numeric_case.hpp"

namespace {

/// The case being run, printed with a finding so that `lever-fit` can reproduce it.
const fuzzcase::Case* g_case = nullptr;

[[noreturn]] void finding(const std::string& what) {
  std::fprintf(stderr, "fuzz_fit_numbers: %s\n", what.c_str());
  if (g_case) std::fprintf(stderr, "--- the record (options: see numeric_case.hpp) ---\n%s", g_case->csv.c_str());
  std::abort();
}

/// The claims every reported covariance must satisfy; `name` says which one failed.
void check_covariance(const char* name, const lever::Params& value, const lever::Params& sigma,
                      const lever::Matrix6& cov, const std::array<bool, lever::kNumParams>& fixed) {
  for (int a = 0; a < lever::kNumParams; ++a) {
    if (!std::isfinite(value(a)) || !std::isfinite(sigma(a))) finding(std::string(name) + ": estimate or sigma not finite");
    for (int b = 0; b < lever::kNumParams; ++b) {
      if (!std::isfinite(cov(a, b))) finding(std::string(name) + ": covariance not finite");
      const double bound = std::sqrt(std::abs(cov(a, a) * cov(b, b)));
      if (std::abs(cov(a, b) - cov(b, a)) > 1e-9 * bound) finding(std::string(name) + ": covariance not symmetric");
      // Cauchy-Schwarz, implied by positive semi-definiteness.
      if (std::abs(cov(a, b)) > (1.0 + 1e-6) * bound) finding(std::string(name) + ": |C_ab| > sqrt(C_aa C_bb)");
    }
    if (cov(a, a) < 0.0) finding(std::string(name) + ": negative variance");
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

/// One run of the case: the report's JSON and table, or the refusal's type and message.
std::string run(const fuzzcase::Case& c) {
  try {
    const lever::Rocket rocket = lever::rocket_preset(c.rocket);
    const lever::TwoBodyModel model(rocket);
    lever::FitSamples samples = lever::select_samples(c.record, c.t_max_ms);
    std::optional<lever::FitResult> lsq;
    std::optional<lever::GraphicalResult> gr;
    if (c.method != lever::Method::kGraphical) {
      lsq = lever::fit(model, samples, c.options);
      check_covariance("least squares (headline)", lsq->value, lsq->sigma, lsq->covariance, lsq->fixed);
      check_covariance("least squares (white)", lsq->value, lsq->sigma_white, lsq->cov_white, lsq->fixed);
      if (!std::isfinite(lsq->chi2) || !std::isfinite(lsq->condition_number)) finding("chi2 or condition not finite");
    }
    if (c.method != lever::Method::kLeastSquares) {
      lever::GraphicalOptions g;
      g.fixed = c.options.fixed;
      gr = lever::graphical(model, samples, g);
      check_covariance("graphical", gr->value, gr->sigma, gr->covariance, gr->fixed);
    }
    lever::ReportContext ctx;
    ctx.input_path = "fuzz.csv";
    ctx.flight = c.record.flight;
    ctx.rocket_source = c.rocket;
    ctx.t_eog_ms = c.record.t_eog_ms;
    ctx.t_max_ms = c.t_max_ms;
    ctx.method = c.method;
    ctx.loss = c.options.loss;
    ctx.fixed = c.options.fixed;
    ctx.pitch_noise_mrad = c.options.pitch_noise_mrad;
    ctx.yaw_noise_mrad = c.options.yaw_noise_mrad;
    const lever::Report report = lever::make_report(ctx, model, std::move(samples), std::move(lsq), std::move(gr));
    const lever::Mallaunch m = lever::mallaunch(model, report.value(), report.covariance());
    if (!std::isfinite(m.magnitude_mrad_s) || !std::isfinite(m.sigma_mrad_s)) finding("mallaunch not finite");
    return lever::to_json(report).dump(1) + lever::format_table(report) + lever::residuals_csv(report);
  } catch (const lever::InputError& e) {
    return std::string("InputError: ") + e.what();
  } catch (const lever::FitError& e) {
    return std::string("FitError: ") + e.what();
  } catch (const lever::ModelError& e) {
    return std::string("ModelError: ") + e.what();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::optional<fuzzcase::Case> c = fuzzcase::make_case(data, size, 160);
  if (!c) return 0;
  g_case = &*c;
  const std::string first = run(*c);
  const std::string second = run(*c);
  if (first != second) finding("two runs of the same case differ:\n--- first ---\n" + first + "\n--- second ---\n" + second);
  return 0;
}
