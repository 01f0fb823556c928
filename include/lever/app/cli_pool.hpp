#pragma once
// `lever-fit pool`: argument handling (docs/pool.md). The work is pool_flights
// (pool/pool.hpp), the views pool/pool_report.

#include <iosfwd>

namespace lever {

/// The subcommand entry (argv[0] == "pool").
int run_pool_command(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace lever
