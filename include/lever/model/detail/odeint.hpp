#pragma once
// Boost.Odeint, included with GCC 12's -Wmaybe-uninitialized silenced for its headers only:
// copying its Runge-Kutta-Fehlberg 7(8) stepper trips a known false positive inside
// explicit_error_generic_rk.hpp. Our own code keeps the warning.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <boost/numeric/odeint.hpp>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
