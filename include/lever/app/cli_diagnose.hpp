#pragma once
// `lever-fit diagnose data.csv [--rocket R] [--json] [--plot FILE] [--effects a,b,...]
// [--significance 0.01] [--max-effects 3]`: the discrepancy workflow of discrepancy.hpp as a
// command. Exit statuses as lever-fit's: 0 done (whatever the verdict), 2 bad invocation,
// 3 bad input file, 4 fit failed.

#include <filesystem>
#include <iosfwd>
#include <string>

#include <nlohmann/json.hpp>

#include "lever/estimation/discrepancy.hpp"

namespace lever {

/// The readable report: residual diagnostics, the candidate tests, one row per step, the
/// verdict and the mallaunch rate under the final model.
std::string format_diagnosis(const DiagnoseResult& result, const std::string& data_path,
                             const std::string& rocket_name, double significance);

/// The same as JSON, schema "lever-fit-diagnose/1" (docs/json-schema.md).
nlohmann::ordered_json diagnosis_json(const DiagnoseResult& result, const std::string& data_path,
                                      const std::string& rocket_name, double significance);

/// Before/after figure: data, base and final model, residuals of both (PLplot, .png/.svg).
void write_diagnosis_plot(const std::filesystem::path& path, const Rocket& rocket, const FitSamples& samples,
                          const DiagnoseResult& result);

/// The subcommand entry of the lever-fit table (argv[0] == "diagnose").
int run_diagnose_command(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace lever
