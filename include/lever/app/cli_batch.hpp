#pragma once
// The subcommands `lever-fit batch` and `lever-fit merge` (src/app/cli_batch.cpp, in the table
// of cli_fit.cpp): flags -> BatchOptions / MergeOptions -> run_batch / run_merge
// (lever/batch/batch.hpp); each returns the exit status.

#include <iosfwd>

namespace lever {

int run_batch_command(int argc, char** argv, std::ostream& out, std::ostream& err);
int run_merge_command(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace lever
