// The one error -> exit status map (error_status.hpp).
#include "lever/error_status.hpp"

#include <exception>

#include <fmt/format.h>

namespace lever {

ErrorExit classify_current_exception(std::string_view context) {
  const auto internal = [&](std::string_view what) {
    return ErrorExit{kExitInternal, context.empty() ? fmt::format("internal error: {}", what)
                                                    : fmt::format("{}: internal error: {}", context, what)};
  };
  try {
    throw;
  } catch (const UsageError& e) {
    return {kExitUsage, e.what()};
  } catch (const ModelError& e) {
    return {kExitUsage, e.what()};
  } catch (const InputError& e) {
    return {kExitInput, e.what()};
  } catch (const FitError& e) {
    return {kExitFit, e.what()};
  } catch (const std::exception& e) {
    return internal(e.what());
  } catch (...) {
    return internal("unknown exception");
  }
}

}  // namespace lever
