#pragma once
// The application edge of the one error map (lever/error_status.hpp: classify_current_exception).
// Every front end (run_fit, the subcommand dispatcher, batch, diagnose, lever-sim) ends its
// work in
//     try { ... } catch (...) { return report_current_exception(err, context); }
// so that one kind of failure gives one status and one message shape everywhere:
//
//   UsageError (a bad flag or argument)      -> 2 kExitUsage
//   ModelError (a request the model rejects) -> 2 kExitUsage
//   InputError (a bad input file)            -> 3 kExitInput
//   FitError   (failed / not identifiable)   -> 4 kExitFit
//   anything else (a bug)                    -> 1 kExitInternal, "CONTEXT: internal error: ..."
// (batch's 5, some flights failed, is a result, not an exception: batch.hpp.)

#include <iosfwd>
#include <string_view>

#include "lever/error_status.hpp"

namespace lever {

/// classify_current_exception, printed as one line by print_error; returns the status.
/// Call only inside a catch block.
int report_current_exception(std::ostream& err, std::string_view context = {});

}  // namespace lever
