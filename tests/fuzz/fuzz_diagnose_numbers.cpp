// The numeric fuzzer for `lever-fit diagnose` on short records (issue 14 item 4): every input
// becomes a VALID record of at most 40 instants (numeric_case.hpp) that runs through the
// discrepancy workflow. It must end in a clean refusal (the library's typed
// errors) or a result whose final fit has finite, consistent numbers, and the same case run
// twice must give the same bytes.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <fmt/format.h>

#include "lever/errors.hpp"
#include "lever/estimation/discrepancy.hpp"
#include "lever/model/rocket.hpp"
#include "numeric_case.hpp"

namespace {

/// The case being run, printed with a finding so that `lever-fit` can reproduce it.
const fuzzcase::Case* g_case = nullptr;

[[noreturn]] void finding(const std::string& what) {
  std::fprintf(stderr, "fuzz_diagnose_numbers: %s\n", what.c_str());
  if (g_case) std::fprintf(stderr, "--- the record (options: see numeric_case.hpp) ---\n%s", g_case->csv.c_str());
  std::abort();
}

void check_fit(const lever::ExtendedFit& f) {
  if (f.theta.size() != f.p || f.sigma.size() != f.p || f.covariance.rows() != f.p || f.covariance.cols() != f.p) {
    finding("extended fit: sizes differ from p");
  }
  if (!std::isfinite(f.rss) || f.rss < 0.0 || !std::isfinite(f.bic)) finding("extended fit: rss or BIC not finite");
  for (int a = 0; a < f.p; ++a) {
    if (!std::isfinite(f.theta(a)) || !std::isfinite(f.sigma(a)) || f.sigma(a) < 0.0) finding("extended fit: estimate or sigma not finite");
    for (int b = 0; b < f.p; ++b) {
      const double bound = std::sqrt(std::abs(f.covariance(a, a) * f.covariance(b, b)));
      if (!std::isfinite(f.covariance(a, b))) finding("extended fit: covariance not finite");
      if (std::abs(f.covariance(a, b) - f.covariance(b, a)) > 1e-9 * bound) finding("extended fit: covariance not symmetric");
    }
  }
}

/// Every number of the result, exactly ("{}" is the shortest round-trip form), in order.
std::string fingerprint(const lever::DiagnoseResult& r) {
  std::string s;
  for (const std::string& e : r.effects_found) s += e + ";";
  for (const lever::DiagnoseStep& st : r.steps) {
    const lever::ExtendedFit& f = st.fit;
    s += fmt::format("\nstep f={} p={} rss={} bic={} white={}:", st.f_statistic, st.p_value, f.rss, f.bic, f.whiteness_p);
    for (Eigen::Index i = 0; i < f.theta.size(); ++i) s += fmt::format(" {}+-{}", f.theta(i), f.sigma(i));
    for (const lever::CandidateTest& c : st.candidates) s += fmt::format(" [{} {} {}]", static_cast<int>(c.effect), c.rss, c.p_value);
  }
  s += fmt::format("\nrates {} {} {} {} {}", r.vibration_rate_mrad_s(0), r.vibration_rate_mrad_s(1), r.other_rate_mrad_s(0),
                   r.other_rate_mrad_s(1), r.vibration_rate_sigma_mrad_s);
  s += fmt::format("\nlb {} {}", r.final_diagnostics.ljung_box.statistic, r.final_diagnostics.ljung_box.p_value);
  return s;
}

std::string run(const fuzzcase::Case& c) {
  try {
    const lever::Rocket rocket = lever::rocket_preset(c.rocket);
    const lever::FitSamples samples = lever::select_samples(c.record, c.t_max_ms);
    lever::DiagnoseOptions options;
    options.max_effects = 1;  // one round of candidates: the short records' cases stay fast
    const lever::DiagnoseResult result = lever::diagnose(rocket, samples, options);
    for (const lever::DiagnoseStep& s : result.steps) check_fit(s.fit);
    return fingerprint(result);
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
  const std::optional<fuzzcase::Case> c = fuzzcase::make_case(data, size, 40);
  if (!c) return 0;
  g_case = &*c;
  const std::string first = run(*c);
  const std::string second = run(*c);
  if (first != second) finding("two runs of the same case differ:\n--- first ---\n" + first + "\n--- second ---\n" + second);
  return 0;
}
