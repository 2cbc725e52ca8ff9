#include "pipeline/geometry/unseen_side.h"

#include "pipeline/geometry/canonical_texture.h"
#include "proto/error.h"

namespace p3d::geometry {

render::Vertices fill_unseen_side(const render::Mesh& in_photo, const render::Vertices& canonical,
                                  const std::vector<int>& mirror) {
  const Eigen::Index n = in_photo.vertices.rows();
  if (canonical.rows() != n || static_cast<Eigen::Index>(mirror.size()) != n) {
    throw Error(ErrorCode::kInvalidArgument, "fill_unseen_side: sizes differ");
  }
  double plane = 0;
  int on_plane = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (mirror[i] < 0 || mirror[i] >= n) {
      throw Error(ErrorCode::kInvalidArgument, "fill_unseen_side: bad mirror index");
    }
    if (mirror[i] == i) {
      plane += canonical(i, 0);
      ++on_plane;
    }
  }
  plane = on_plane ? plane / on_plane : canonical.col(0).mean();
  // The photo looks along +z: a surface faces it by the cosine -n.z.
  const render::Vertices normals = render::vertex_normals(in_photo);
  render::Vertices out = canonical;
  for (Eigen::Index i = 0; i < n; ++i) {
    const int m = mirror[i];
    if (m == i) continue;
    const MirrorBlend blend = mirror_blend(-normals(i, 2), -normals(m, 2));
    if (blend.mirror <= 0) continue;
    const Eigen::RowVector3d mirrored(2 * plane - canonical(m, 0), canonical(m, 1),
                                      canonical(m, 2));
    out.row(i) =
        (blend.own * canonical.row(i) + blend.mirror * mirrored) / (blend.own + blend.mirror);
  }
  return out;
}

}  // namespace p3d::geometry
