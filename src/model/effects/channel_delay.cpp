// channel_delay (docs/diagnose.md §13): commutated telemetry that tags both channels of a frame
// with one time, though one channel is read delta after the other. The yaw channel's sample
// tagged t was taken at t - delta on the lever's clock (delta < 0: the pitch channel is the
// late one, seen as the yaw's tags early; a common shift of both is the EOG offset, §8).
#include <span>

#include "lever/model/effects.hpp"

namespace lever::effects {

// The first stage on the lever's signal path: a channel's own tags, before the lever's clock
// (§9) and the EOG (§8) act on both.
void channel_delay_time_map(std::span<const double> x, LeverChannel channel, std::span<double> t, double ms) {
  if (channel != LeverChannel::kYaw) return;
  for (double& v : t) v = v - x[0] * ms;
}

}  // namespace lever::effects
