#pragma once
// The canonical head frame (geometry_stage.h): a face's mesh and its 68 landmarks turned there
// from the photo's frame. Both come with the side the photo hardly sees shaped like the seen
// one (unseen_side.h), so that the landmarks the deformation is steered by lie on the mesh it
// deforms.

#include "pipeline/face/face_detector.h"
#include "pipeline/face/head_pose.h"
#include "pipeline/render/mesh.h"

namespace p3d::geometry {

// The turn that frontalises a head of pose `pose` (its rotation, centre and scale) and keeps its
// pitch: the head frame shows the head pitched about the image's x axis only. (Taking out yaw
// and roll alone, head_rotation(yaw, 0, roll), would leave the pitch about an axis turned with
// the head, which reads as a roll of a few degrees on a turned, tilted head.)
face::HeadPose head_frame_turn(const face::HeadPose& pose);

// rotation^T (v - centre) + centre for every row (into the head frame), or its inverse.
render::Vertices turn_vertices(const render::Vertices& v, const face::HeadPose& turn,
                               bool to_canonical);

// The 468 points as a mesh of the face mesh's topology (face_topology.h), in their frame.
render::Mesh face_mesh(const face::Mesh468& points);

// The vertices of `in_photo`, the 468-point face mesh in the photo's frame, in the head frame
// with the unseen side filled.
render::Vertices canonical_vertices(const render::Mesh& in_photo, const face::HeadPose& turn);

// The landmarks with the head's turn taken out: the filled head-frame mesh's own 68 points plus
// the detector's offset from the photo mesh's points, turned back likewise. Where the photo sees
// a jaw point worse than its mirror point, the offset is the mirror image of that point's,
// blended as the mesh is: a 2D detector puts a turned face's far jaw on the silhouette, slid
// along it, and that slide, turned back, put the deformation's jaw handles lower on one side of
// a three-quarter photo than on the other. The inner points keep their own offsets: the
// detector sees a far eye or brow well enough, and their mirrored offsets moved a turned
// photo's nose off the eyes' midline. For a frontal, symmetric face this returns `landmarks`.
Landmarks68 frontal_landmarks(const face::FaceAnalyzer& analyzer, const Landmarks68& landmarks,
                              const face::Mesh468& mesh, const face::HeadPose& turn);

}  // namespace p3d::geometry
