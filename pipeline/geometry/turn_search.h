#pragma once
// The search behind head-pose refinement (pose_refinement.h), apart from the face models: an
// estimate of a head's yaw and roll is corrected by what a look at the head, turned back by the
// estimate, still sees. A look is a face mesh run on a drawing, so it can misread by a few
// degrees; the search keeps the estimate whose look read most frontal rather than trusting the
// last correction.

#include <functional>
#include <optional>

namespace p3d::geometry {

struct Turn {
  double yaw_deg = 0;
  double roll_deg = 0;
};

// The turn still seen when the head is turned back by `estimate`; nullopt when the look shows
// no face.
using LookFn = std::function<std::optional<Turn>(const Turn& estimate)>;

struct TurnSearchOptions {
  int max_rounds = 4;
  double settled_deg = 0.25;  // a look that sees less than this ends the search
  // No estimate moves further than this from the initial one. On eval-pose's cases the real
  // corrections reach about 6 degrees of yaw and 12 of roll; a larger one is a look misreading a
  // badly drawn face (a strongly turned caricature read 24 degrees more, then 37).
  double max_change_deg = 10;
};

struct TurnSearch {
  Turn turn;
  int rounds = 0;           // corrections made
  double residual_deg = 0;  // the largest angle the kept estimate's look saw; 0 if none was read
};

// Corrects `initial` by successive looks. The last correction, never looked at, is kept only
// while each look saw less than every look before it; otherwise, and when a look shows no face,
// the search returns the estimate whose look saw the least.
TurnSearch search_turn(const Turn& initial, const LookFn& look,
                       const TurnSearchOptions& options = {});

}  // namespace p3d::geometry
