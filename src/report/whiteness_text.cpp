// The words of a whiteness test (whiteness_text.hpp).
#include "lever/report/whiteness_text.hpp"

#include <fmt/format.h>

namespace lever {

std::string whiteness_text(double q, double lags, double p, double level) {
  return fmt::format("Ljung-Box Q = {:.2f} on {:.0f} lags, p = {:.3g}: {} at the {:g} level", q, lags, p,
                     p < level ? "NOT white" : "white", level);
}

}  // namespace lever
