#include "pipeline/geometry/turn_search.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace p3d::geometry {

TurnSearch search_turn(const Turn& initial, const LookFn& look, const TurnSearchOptions& options) {
  TurnSearch out;
  Turn estimate = initial, best = initial;
  double best_residual = std::numeric_limits<double>::infinity();
  bool converging = true;
  const auto clamped = [&](double value, double centre) {
    return std::clamp(value, centre - options.max_change_deg, centre + options.max_change_deg);
  };
  for (int round = 0; round < options.max_rounds; ++round) {
    const std::optional<Turn> seen = look(estimate);
    if (!seen) {
      converging = false;
      break;
    }
    const double residual = std::max(std::abs(seen->yaw_deg), std::abs(seen->roll_deg));
    converging = residual < best_residual;
    if (converging) {
      best_residual = residual;
      best = estimate;
    }
    if (residual < options.settled_deg) break;
    estimate.yaw_deg = clamped(estimate.yaw_deg + seen->yaw_deg, initial.yaw_deg);
    estimate.roll_deg = clamped(estimate.roll_deg + seen->roll_deg, initial.roll_deg);
    ++out.rounds;
  }
  out.turn = converging ? estimate : best;
  out.residual_deg = std::isfinite(best_residual) ? best_residual : 0;
  return out;
}

}  // namespace p3d::geometry
