#pragma once
// `lever-fit plan`: argument handling of the plan of a proposed optical-lever setup
// (method in docs/plan.md). The work is make_plan (estimation/plan.hpp), the views are
// report/plan_report.

#include <iosfwd>

#include "lever/estimation/plan.hpp"
#include "lever/report/plan_report.hpp"

namespace lever {

/// The subcommand entry (argv[0] == "plan").
int run_plan_command(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace lever
