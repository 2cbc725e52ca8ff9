#include "pipeline/geometry/turn_search.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace p3d::geometry {
namespace {

// A look that reads the true turn's remainder exactly, scaled by `gain` (a face mesh reports a
// strongly turned head as turned less than it is: gain < 1).
LookFn linear_look(Turn truth, double gain, std::vector<Turn>* seen_estimates = nullptr) {
  return [=](const Turn& estimate) -> std::optional<Turn> {
    if (seen_estimates) seen_estimates->push_back(estimate);
    return Turn{gain * (truth.yaw_deg - estimate.yaw_deg),
                gain * (truth.roll_deg - estimate.roll_deg)};
  };
}

TEST(TurnSearch, ConvergesOnTheTrueTurnWhenLooksReadItLess) {
  const TurnSearch s = search_turn({20, 1}, linear_look({30, -2}, 0.8), {8, 0.25, 25});
  EXPECT_NEAR(s.turn.yaw_deg, 30, 0.1);
  EXPECT_NEAR(s.turn.roll_deg, -2, 0.1);
  EXPECT_LT(s.residual_deg, 0.25);
  EXPECT_GE(s.rounds, 3);
}

TEST(TurnSearch, StopsWhenSettledAndNeverMovesFurtherThanTheLimit) {
  std::vector<Turn> looked;
  const TurnSearch settled = search_turn({30, 0}, linear_look({30.1, 0}, 1, &looked));
  EXPECT_EQ(settled.rounds, 0);
  EXPECT_EQ(looked.size(), 1u);
  EXPECT_DOUBLE_EQ(settled.turn.yaw_deg, 30);

  const TurnSearch far = search_turn({0, 0}, linear_look({80, 0}, 1), {4, 0.25, 25});
  EXPECT_DOUBLE_EQ(far.turn.yaw_deg, 25);
}

TEST(TurnSearch, AMisreadLastLookDoesNotUndoTheBestEstimate) {
  // The looks read 3.1, then 1.1 (the estimate is closer), then misread by 2.8 the other way:
  // the last correction would undo the one before; the estimate whose look read 1.1 is kept.
  const std::vector<double> reads = {3.1, 1.1, -2.8, 0.5};
  std::vector<Turn> looked;
  const LookFn look = [&](const Turn& estimate) -> std::optional<Turn> {
    looked.push_back(estimate);
    return Turn{reads[looked.size() - 1], 0};
  };
  const TurnSearch s = search_turn({30, 0}, look, {3, 0.25, 25});
  ASSERT_EQ(looked.size(), 3u);
  EXPECT_DOUBLE_EQ(s.turn.yaw_deg, 33.1);
  EXPECT_DOUBLE_EQ(s.residual_deg, 1.1);
}

TEST(TurnSearch, ALookWithoutAFaceFallsBackToTheBestReadEstimate) {
  int calls = 0;
  const LookFn look = [&](const Turn&) -> std::optional<Turn> {
    if (calls++ == 0) return Turn{4, 2};
    return std::nullopt;
  };
  const TurnSearch s = search_turn({10, 0}, look);
  EXPECT_DOUBLE_EQ(s.turn.yaw_deg, 10);
  EXPECT_DOUBLE_EQ(s.turn.roll_deg, 0);
  EXPECT_DOUBLE_EQ(s.residual_deg, 4);

  const TurnSearch none = search_turn({10, 3}, [](const Turn&) { return std::optional<Turn>(); });
  EXPECT_DOUBLE_EQ(none.turn.yaw_deg, 10);
  EXPECT_DOUBLE_EQ(none.residual_deg, 0);
}

}  // namespace
}  // namespace p3d::geometry
