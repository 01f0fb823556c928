#pragma once
// The one map from errors to exit statuses and messages, at the application edge. Every
// front end (run_fit, the subcommand dispatcher, batch, diagnose, lever-sim) ends its work in
//     try { ... } catch (...) { return report_current_exception(err); }
// so that one kind of failure gives one status and one message shape everywhere.
//
//   UsageError (a bad flag or argument)     -> 2 kExitUsage
//   ModelError (a request the model rejects) -> 2 kExitUsage
//   InputError (a bad input file)           -> 3 kExitInput
//   FitError   (failed / not identifiable)  -> 4 kExitFit
//   anything else (a bug)                   -> 1 kExitInternal, "internal error: ..."
// (batch's 5, some flights failed, is a result, not an exception: batch.hpp.)

#include <iosfwd>
#include <stdexcept>
#include <string>
#include <string_view>

#include "lever/errors.hpp"

namespace lever {

// UsageError, ErrorExit, kExitInternal and classify_current_exception live in lever/errors.hpp
// (the batch layer, below the app, classifies each flight's error with the same map).

/// classify_current_exception, printed as one line by print_error; returns the status.
int report_current_exception(std::ostream& err, std::string_view context = {});

}  // namespace lever
