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

using fuzzcase::finding;

void check_fit(const lever::ExtendedFit& f) {
  if (f.theta.size() != f.p || f.sigma.size() != f.p || f.covariance.rows() != f.p || f.covariance.cols() != f.p) {
    finding("extended fit: sizes differ from p");
  }
  if (!std::isfinite(f.rss) || f.rss < 0.0 || !std::isfinite(f.bic)) finding("extended fit: rss or BIC not finite");
  for (int a = 0; a < f.p; ++a) {
    if (!std::isfinite(f.theta(a)) || !std::isfinite(f.sigma(a)) || f.sigma(a) < 0.0) finding("extended fit: estimate or sigma not finite");
  }
  fuzzcase::check_symmetric_bounded("extended fit", f.covariance);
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
  const lever::Headline& h = r.headline;
  s += fmt::format("\nrates {} {} {} {} {} {} {}", h.total.rate_mrad_s(0), h.total.rate_mrad_s(1), h.rate_mrad_s,
                   h.rate_sigma_mrad_s, h.total_rate_mrad_s, h.total_sigma_mrad_s, h.determined);
  for (const lever::ModelHeadline& m : h.models) s += fmt::format(" [{} {}]", m.bic, m.weight);
  s += fmt::format("\nlb {} {}", r.final_diagnostics.ljung_box.statistic, r.final_diagnostics.ljung_box.p_value);
  return s;
}

/// One run of the case: the diagnosis as the typed entry every front end calls gives it (as
/// `lever-fit diagnose FILE`, the whole record: the case's fit window is not used).
std::string run(const fuzzcase::Case& c) {
  lever::DiagnoseOptions options;
  options.max_effects = 1;  // one round of candidates: the short records' cases stay fast
  const lever::DiagnoseResult result = lever::diagnose_flight(c.record, lever::rocket_preset(c.rocket), options);
  for (const lever::DiagnoseStep& s : result.steps) check_fit(s.fit);
  return fingerprint(result);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzzcase::g_target = "fuzz_diagnose_numbers";
  return fuzzcase::run_twice(data, size, 40, run);
}
