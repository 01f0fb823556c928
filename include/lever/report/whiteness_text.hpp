#pragma once
// How the fit's and diagnose's views word a residual whiteness test, so that the same kind of
// residual reads the same in both: the statistic, its p-value, and the verdict at the level the
// report states.

#include <string>

namespace lever {

/// "Ljung-Box Q = 31.20 on 17 lags, p = 0.0154: NOT white at the 0.05 level".
std::string whiteness_text(double q, double lags, double p, double level);

}  // namespace lever
