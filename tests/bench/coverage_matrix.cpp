// The coverage matrix of diagnose's headline (tests/support/coverage_matrix.hpp): simulated records with
// every catalog effect x GEM 7 and GEM 8, clean and long high-rate clean records; for each,
// does the reported total transverse rate at EOG lie within 1, 2, 3 of its sigmas of the
// nonlinear simulation's H_perp / I_T? Prints the table (diagnose per effect x rocket, per
// effect, overall; the plain fit on the clean records) to standard output, byte-identical for
// a seed whatever --jobs; the run time goes to standard error. Not a benchmark:
//
//   build/coverage_matrix [--records N] [--clean N] [--high-rate N] [--seed S]
//                         [--effects a,b] [--jobs J] [--records-out FILE]
//   build/coverage_matrix --case KIND:ROCKET:SEED     (one record, e.g. a table's worst)
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "lever/estimation/discrepancy.hpp"
#include "lever/sim/simulate.hpp"

using namespace lever;

#include "../support/coverage_matrix.hpp"

namespace {

[[noreturn]] void usage(const std::string& why) {
  std::fprintf(stderr,
               "coverage_matrix: %s\n"
               "usage: coverage_matrix [--records N] [--clean N] [--high-rate N] [--seed S] [--effects a,b]\n"
               "                       [--jobs J] [--records-out FILE] [--limits] | --case KIND:ROCKET:SEED [--write-record F]\n"
               "  --records N   records per effect x rocket (default 60)\n"
               "  --clean N     clean records, split between the rockets (default 200)\n"
               "  --high-rate N clean 1-5 kHz 500 ms records, split between the rockets (default 80)\n"
               "  --seed S      the matrix's seed (default 22); the defaults are the [coverage] test's\n"
               "  --effects L   comma-separated kinds: catalog effects, clean, clean-highrate (default all)\n"
               "  --jobs J      threads (default: hardware threads); the output does not depend on it\n"
               "  --limits      print each record's conditions, detection limit and effect size only\n"
               "  --write-record F  with --case: also write the record as lever-csv to F\n",
               why.c_str());
  std::exit(2);
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> v;
  std::string cur;
  for (char ch : s) {
    if (ch == sep) {
      v.push_back(cur);
      cur.clear();
    } else {
      cur += ch;
    }
  }
  v.push_back(cur);
  return v;
}

std::string join(const std::vector<std::string>& v, const char* sep) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? sep : "") + v[i];
  return s;
}

std::string frac(int k, int n) { return n ? fmt::format("{}/{} {:.0f}%", k, n, 100.0 * k / n) : "-"; }

std::string stats_row(const std::string& kind, const std::string& rocket, const CoverageStats& s) {
  const std::string worst =
      std::isnan(s.worst_z) ? "-" : fmt::format("{:+.2f} (seed {})", s.worst_z, s.worst_seed);
  return fmt::format("| {} | {} | {} | {} | {} | {} | {:.2f} | {} | {} |\n", kind, rocket, s.n, frac(s.within1, s.n),
                     frac(s.within2, s.n), frac(s.within3, s.n), s.median_abs_z, worst, s.failed);
}

const char* kHeader =
    "| kind | rocket | n | within 1 sigma | within 2 sigma | within 3 sigma | median abs z | worst z (seed) | "
    "no rate |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";

std::string record_line(const CoverageOutcome& o) {
  const std::string found = o.diagnose_error.empty() ? (o.effects_found.empty() ? "none" : join(o.effects_found, "+"))
                                                     : "error: " + o.diagnose_error;
  return fmt::format(
      "{} {} {} magnitude {:.6g} {}{} limit {:.6g}{} truth {:.6f} diagnose {:.6f} +- {:.6f} z {:+.3f} fit {:.6f} +- "
      "{:.6f} z {:+.3f} found {} verdict {} models {}{}{}\n",
      o.c.kind, o.c.rocket, o.c.seed, o.c.magnitude, o.c.unit.empty() ? "-" : o.c.unit, o.c.capped ? " (capped)" : "",
      o.c.limit, o.c.redraws ? fmt::format(" (conditions drawn {} times)", o.c.redraws + 1) : "", o.truth,
      o.diagnose.magnitude, o.diagnose.sigma, o.z_diagnose, o.fit.magnitude, o.fit.sigma, o.z_fit, found,
      o.verdict.empty() ? "-" : o.verdict, o.credible_models, o.determined ? "" : " undetermined",
      o.fit_error.empty() ? "" : " fit-error: " + o.fit_error);
}

}  // namespace

int main(int argc, char** argv) {
  CoverageConfig cfg;
  int jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::string records_out, one_case, record_out;
  bool limits_only = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) usage(a + " needs a value");
      return argv[++i];
    };
    auto number = [&](long lo) {
      const std::string v = value();
      char* end = nullptr;
      const long long n = std::strtoll(v.c_str(), &end, 10);
      if (end == v.c_str() || *end != '\0' || n < lo) usage(a + ": not a whole number >= " + std::to_string(lo));
      return n;
    };
    if (a == "--records") cfg.per_cell = static_cast<int>(number(0));
    else if (a == "--clean") cfg.clean = static_cast<int>(number(0));
    else if (a == "--high-rate") cfg.high_rate = static_cast<int>(number(0));
    else if (a == "--seed") cfg.seed = static_cast<std::uint64_t>(number(0));
    else if (a == "--jobs") jobs = static_cast<int>(number(1));
    else if (a == "--effects") cfg.kinds = split(value(), ',');
    else if (a == "--records-out") records_out = value();
    else if (a == "--case") one_case = value();
    else if (a == "--write-record") record_out = value();
    else if (a == "--limits") limits_only = true;
    else if (a == "--help" || a == "-h") usage("the coverage matrix of the reported mallaunch rate");
    else usage("unknown argument " + a);
  }
  const std::vector<std::string> known = known_kinds();
  for (const std::string& k : cfg.kinds)
    if (std::find(known.begin(), known.end(), k) == known.end()) usage("no such kind " + k);

  if (!one_case.empty()) {
    const std::vector<std::string> p = split(one_case, ':');
    if (p.size() != 3 || (p[1] != "gem7" && p[1] != "gem8")) usage("--case KIND:ROCKET:SEED");
    const CaseSpec spec{p[0], p[1], std::strtoull(p[2].c_str(), nullptr, 10)};
    if (!record_out.empty()) {  // the record itself, for lever-fit and diagnose by hand
      std::ofstream out(record_out);
      write_lever_csv(out, coverage_record(make_coverage_case(spec.kind, spec.rocket, spec.seed)));
      if (!out) usage("--write-record: cannot write " + record_out);
    }
    const CoverageOutcome o = run_coverage_case(spec);
    std::fputs(record_line(o).c_str(), stdout);
    // The true EOG state, to simulate the record again by hand (lever-sim's flags, mrad, mrad/s).
    const SimRequest& r = o.c.request;
    std::fprintf(stderr,
                 "coverage_matrix: truth --pitch0-mrad %.9g --yaw0-mrad %.9g --pitch-rate0-mrad-s %.9g "
                 "--yaw-rate0-mrad-s %.9g --alpha-y-mrad %.9g --alpha-z-mrad %.9g --dt-ms %.9g --t-end-ms %.9g "
                 "--noise-mrad %.9g (jitter %d, spin %.9g rad/s)\n",
                 1e3 * r.truth(0), 1e3 * r.truth(1), 1e3 * r.truth(2), 1e3 * r.truth(3), 1e3 * r.truth(4),
                 1e3 * r.truth(5), r.dt_ms, r.t_end_ms, r.noise_mrad, o.c.jitter ? 1 : 0, r.rocket.spin_rate_rad_s);
    std::fprintf(stderr, "coverage_matrix: diagnose %.2f s\n", o.diagnose_seconds);
    return 0;
  }

  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<CaseSpec> specs = coverage_specs(cfg);
  if (limits_only) {  // the records' conditions and effect sizes, nothing simulated
    for (const CaseSpec& s : specs) {
      const CoverageCase c = make_coverage_case(s.kind, s.rocket, s.seed);
      const SimRequest& r = c.request;
      std::fputs(fmt::format("{} {} {} dt {:.3f} ms t_end {:.1f} ms noise {:.3f} jitter {} |dN| {:.1f} limit {:.6g} "
                             "magnitude {:.6g} {}{}\n",
                             s.kind, s.rocket, s.seed, r.dt_ms, r.t_end_ms, r.noise_mrad, c.jitter ? 1 : 0,
                             1e3 * r.truth.segment<2>(2).norm(), c.limit, c.magnitude, c.unit, c.capped ? " (capped)" : "")
                     .c_str(),
                 stdout);
    }
    return 0;
  }
  const std::vector<CoverageOutcome> out = run_coverage(specs, jobs);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  std::string kinds_run;
  for (const std::string& k : known) {
    bool any = false;
    for (const CoverageOutcome& o : out) any = any || o.c.kind == k;
    if (any) kinds_run += (kinds_run.empty() ? "" : ",") + k;
  }
  std::string text = fmt::format(
      "coverage matrix, seed {}: {} records per effect x rocket, {} clean, {} high-rate clean ({} records); "
      "truth: H_perp / I_T at true EOG of the nonlinear simulation; z = (reported - truth) / sigma\n\n",
      cfg.seed, cfg.per_cell, cfg.clean, cfg.high_rate, out.size());
  text += "diagnose, per kind x rocket:\n\n";
  text += kHeader;
  for (const std::string& k : split(kinds_run, ','))
    for (const char* r : {"gem7", "gem8"}) {
      const CoverageStats s = coverage_stats(out, [&](const CoverageOutcome& o) { return o.c.kind == k && o.c.rocket == r; }, false);
      if (s.n) text += stats_row(k, r, s);
    }
  text += "\ndiagnose, per kind (both rockets) and overall:\n\n";
  text += kHeader;
  for (const std::string& k : split(kinds_run, ','))
    text += stats_row(k, "both", coverage_stats(out, [&](const CoverageOutcome& o) { return o.c.kind == k; }, false));
  text += stats_row("overall", "both", coverage_stats(out, [](const CoverageOutcome&) { return true; }, false));

  auto clean = [](const CoverageOutcome& o) { return o.c.kind == kCleanKind || o.c.kind == kHighRateKind; };
  text += "\nplain fit on the clean records:\n\n";
  text += kHeader;
  for (const std::string& k : {kCleanKind, kHighRateKind})
    for (const char* r : {"gem7", "gem8"}) {
      const CoverageStats s = coverage_stats(out, [&](const CoverageOutcome& o) { return o.c.kind == k && o.c.rocket == r; }, true);
      if (s.n) text += stats_row(k, r, s);
    }
  text += stats_row("clean + high-rate", "both", coverage_stats(out, clean, true));

  // Clean records with nothing named: the diagnose total against the plain fit's rate, and
  // its sigma against the plain fit's (equal to 1e-9 relative; sigma within 10%).
  int nothing = 0, equal = 0, sigma_ok = 0;
  double worst_rel = 0.0, worst_sig = 0.0;
  for (const CoverageOutcome& o : out) {
    if (!clean(o) || !o.effects_found.empty() || !o.diagnose_error.empty() || !o.fit_error.empty()) continue;
    ++nothing;
    const double rel = std::abs(o.diagnose.magnitude - o.fit.magnitude) / o.fit.magnitude;
    const double sig = std::abs(o.diagnose.sigma / o.fit.sigma - 1.0);
    equal += rel <= 1e-9;
    sigma_ok += sig <= 0.1;
    worst_rel = std::max(worst_rel, rel);
    worst_sig = std::max(worst_sig, sig);
  }
  int clean_n = 0;
  for (const CoverageOutcome& o : out) clean_n += clean(o);
  text += fmt::format(
      "\nclean records with nothing named: {} of {}; diagnose total = plain fit to 1e-9: {}, largest difference "
      "{:.3g} relative; diagnose sigma within 10% of the plain fit's: {}, largest |ratio - 1| {:.3g}\n",
      nothing, clean_n, frac(equal, nothing), worst_rel, frac(sigma_ok, nothing), worst_sig);
  std::fputs(text.c_str(), stdout);

  if (!records_out.empty()) {
    std::ofstream f(records_out);
    for (const CoverageOutcome& o : out) f << record_line(o);
    if (!f) {
      std::fprintf(stderr, "coverage_matrix: cannot write %s\n", records_out.c_str());
      return 3;
    }
  }
  std::fprintf(stderr, "coverage_matrix: %zu records in %.1f s wall on %d threads\n", out.size(), wall, jobs);
  // The slowest records (wall time of diagnose alone; it depends on the machine's load, so it is
  // never in the table).
  std::vector<const CoverageOutcome*> by_time;
  for (const CoverageOutcome& o : out) by_time.push_back(&o);
  std::sort(by_time.begin(), by_time.end(),
            [](const CoverageOutcome* a, const CoverageOutcome* b) { return a->diagnose_seconds > b->diagnose_seconds; });
  for (std::size_t i = 0; i < std::min<std::size_t>(by_time.size(), 10); ++i) {
    const CoverageOutcome& o = *by_time[i];
    const std::size_t n = std::max(o.c.request.t_end_ms / o.c.request.dt_ms, 0.0) + 1;
    std::fprintf(stderr, "  slowest %zu: %s:%s:%llu %.2f s (%zu samples per channel, found %s)\n", i + 1,
                 o.c.kind.c_str(), o.c.rocket.c_str(), static_cast<unsigned long long>(o.c.seed), o.diagnose_seconds, n,
                 o.effects_found.empty() ? "none" : join(o.effects_found, "+").c_str());
  }
  return 0;
}
