#pragma once
// `lever-fit diagnose data.csv [--rocket R] [--json] [--plot FILE] [--effects a,b,...]
// [--significance 0.01] [--max-effects 3]`: the discrepancy workflow of discrepancy.hpp as a
// command. Exit statuses as lever-fit's: 0 done (whatever the verdict), 2 bad invocation,
// 3 bad input file, 4 fit failed.

#include <filesystem>
#include <iosfwd>
#include <string>

#include "lever/report/diagnosis_report.hpp"

namespace lever {

/// The subcommand entry of the lever-fit table (argv[0] == "diagnose").
int run_diagnose_command(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace lever
