// Errors to exit statuses at the application edge (exit_status.hpp).
#include "lever/app/exit_status.hpp"

#include <ostream>

#include "lever/app/cli_fit.hpp"

namespace lever {

int report_current_exception(std::ostream& err, std::string_view context) {
  const ErrorExit e = classify_current_exception(context);
  print_error(err, e.message);
  return e.status;
}

}  // namespace lever
