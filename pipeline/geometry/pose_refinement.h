#pragma once
// Head pose by analysis and synthesis. The face mesh reports a strongly turned head as turned
// less than it is (face/head_pose.h), so its pose is refined by looking at the result: the face
// is turned to frontal by the current estimate, drawn with the image's own colours, and the face
// mesh is run on that picture; whatever turn it still sees there is taken out too, until the
// drawn face reads frontal. Near frontal the face mesh is accurate, so a few rounds suffice.
// The search runs on the image and on its mirror image, and the two turns are averaged: a look
// can misread by a few degrees, and a caricature and its mirror image were once refined 8
// degrees of roll apart, their shapes 5.6 % of the face width from mirror images.
//
// Only yaw and roll are taken out; pitch is measured and kept. The face mesh puts the pitch of a
// level, camera-facing head anywhere from about -10 to -20 degrees depending on the face and the
// style (a frontal official portrait reads -9, a Picasso -22), and taking that out tilted level
// heads back, so that the frontal view looked up their nose.

#include <opencv2/core.hpp>

#include "pipeline/face/head_pose.h"

namespace p3d::geometry {

struct PoseRefinement {
  face::HeadPose pose;      // refined yaw and roll, the face mesh's pitch
  face::HeadPose turn;      // what frontalising takes out: all but a pitch (head_frame_turn)
  face::HeadPose initial;   // the face mesh's own estimate
  int rounds = 0;           // corrections made in both searches, one a search went back on included
  double residual_deg = 0;  // the turn still seen in the kept estimates' pictures, averaged
};

// `mesh` is the face's 468-point mesh on `image` (8-bit BGR). The rounds follow search_turn
// (turn_search.h): a round whose picture shows no face, or a look that undoes the rounds before,
// ends the refinement at the estimate whose picture read most frontal; yaw and roll change by at
// most 10 degrees each (a look at a badly drawn face must not spin the head).
PoseRefinement refine_head_pose(const face::FaceAnalyzer& analyzer, const cv::Mat& image,
                                const face::Mesh468& mesh, int max_rounds = 4);

}  // namespace p3d::geometry
