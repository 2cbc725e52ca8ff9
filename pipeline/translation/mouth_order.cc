#include "pipeline/translation/mouth_order.h"

#include <algorithm>
#include <array>

namespace p3d::translation {

MouthOrderReport keep_mouth_order(Landmarks& l) {
  // Outer upper, inner upper, inner lower, outer lower edge of each column.
  constexpr std::array<std::array<int, 4>, 3> kColumns{
      {{50, 61, 67, 58}, {51, 62, 66, 57}, {52, 63, 65, 56}}};
  MouthOrderReport report;
  for (const auto& [outer_up, inner_up, inner_down, outer_down] : kColumns) {
    double& up = l.at(inner_up)[1];
    double& down = l.at(inner_down)[1];
    if (up > down) {
      report.crossed_px = std::max(report.crossed_px, up - down);
      up = down = 0.5 * (up + down);
      report.moved_points += 2;
    }
    if (l.at(outer_up)[1] > up) l[outer_up][1] = up, ++report.moved_points;
    if (l.at(outer_down)[1] < down) l[outer_down][1] = down, ++report.moved_points;
  }
  return report;
}

}  // namespace p3d::translation
