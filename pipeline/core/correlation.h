#pragma once
// Pearson correlation of two series: how the reenactment's openings follow the driving video's
// (reenactment/motion.h, evaluation/reenactment_evaluation.h).

#include <vector>

namespace p3d::core {

// Over the first min(a.size(), b.size()) values; 0 when fewer than two or either is constant.
double pearson(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace p3d::core
