#include "pipeline/translation/evaluation.h"

#include <array>
#include <functional>
#include <map>
#include <set>

#include "pipeline/face/mirror.h"
#include "pipeline/translation/landmark_translator.h"
#include "pipeline/translation/model_files.h"
#include "pipeline/translation/statistics.h"
#include "proto/error.h"

namespace p3d::translation {
namespace {

std::vector<Landmarks> pick(const std::vector<LandmarkSample>& samples, const nlohmann::json& ids,
                            const std::string& what) {
  std::map<std::string, const Landmarks*> by_id;
  for (const LandmarkSample& s : samples) by_id[s.id] = &s.points;
  std::vector<Landmarks> picked;
  for (const auto& id : ids) {
    const auto it = by_id.find(id.get<std::string>());
    if (it == by_id.end()) {
      throw Error(ErrorCode::kInvalidArgument, "held-out " + what + " sample '" +
                                                   id.get<std::string>() +
                                                   "' is not in the given landmark data");
    }
    picked.push_back(*it->second);
  }
  return picked;
}

using Translate = std::function<Landmarks(const Landmarks& content, const Landmarks& style)>;

Eigen::MatrixXd stack(const std::vector<Eigen::VectorXd>& rows) {
  Eigen::MatrixXd m(rows.size(), rows.empty() ? 0 : rows[0].size());
  for (size_t i = 0; i < rows.size(); ++i) m.row(i) = rows[i].transpose();
  return m;
}

int covariance_rank(const Eigen::MatrixXd& samples) {
  const Eigen::MatrixXd centred = samples.rowwise() - samples.colwise().mean();
  const Eigen::VectorXd values =
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(centred.transpose() * centred).eigenvalues();
  return int((values.array() > 1e-9 * values.maxCoeff()).count());
}

// The held-out data in the reference model's PCA space, with the two cross-fitting halves.
class Protocol {
 public:
  // `linear` gives each pair's offset direction, l_z - l_x, that rows are compared with.
  Protocol(const ModelGeometry& model, std::vector<Landmarks> content, std::vector<Landmarks> style,
           std::vector<int> half, const Translate& linear)
      : model_(model),
        content_(std::move(content)),
        style_(std::move(style)),
        half_(std::move(half)) {
    for (const Landmarks& x : content_) content_rows_.push_back(encode(x));
    for (size_t i = 0; i < content_.size(); ++i) {
      for (const Landmarks& y : style_) {
        linear_offsets_.push_back(encode(linear(content_[i], y)) - content_rows_[i]);
      }
    }
    std::vector<Eigen::VectorXd> all, by_half[2];
    for (size_t j = 0; j < style_.size(); ++j) {
      all.push_back(encode(style_[j]));
      by_half[half_[j]].push_back(all.back());
    }
    reference_ = stack(all);
    for (int h = 0; h < 2; ++h) half_reference_[h] = stack(by_half[h]);
  }

  Eigen::VectorXd encode(const Landmarks& pixels) const {
    return model_.encode(model_.align(pixels));
  }
  const Eigen::MatrixXd& reference() const { return reference_; }
  size_t half_size() const { return size_t(half_reference_[0].rows()); }

  // Every held-out photo with every held-out style.
  EvalRow row(const std::string& name, const Translate& translate) const {
    std::vector<Eigen::VectorXd> all, by_half[2];
    EvalRow row{name};
    for (size_t i = 0; i < content_.size(); ++i) {
      for (size_t j = 0; j < style_.size(); ++j) {
        const Eigen::VectorXd z = encode(translate(content_[i], style_[j]));
        const Eigen::VectorXd offset = z - content_rows_[i];
        const Eigen::VectorXd& reference = linear_offsets_[i * style_.size() + j];
        row.offset += offset.norm();
        const double norms = offset.norm() * reference.norm();
        if (norms > 0) row.follows += offset.dot(reference) / norms;
        all.push_back(z);
        by_half[half_[j]].push_back(z);
      }
    }
    row.samples = all.size();
    row.offset /= double(all.size());
    row.follows /= double(all.size());
    fill_distances(stack(all), {stack(by_half[0]), stack(by_half[1])}, row);
    return row;
  }

  // Real art that is no translation: its distance to the held-out art.
  EvalRow real_art_row(const std::string& name, const std::vector<Landmarks>& art) const {
    std::vector<Eigen::VectorXd> rows;
    for (const Landmarks& y : art) rows.push_back(encode(y));
    const Eigen::MatrixXd m = stack(rows);
    EvalRow row{name};
    row.samples = rows.size();
    row.translates = false;
    // Not a translation: the same sets stand against each half.
    fill_distances(m, {m, m}, row);
    return row;
  }

 private:
  // `by_half[h]`: what was made from the styles of half h, measured against the other half.
  void fill_distances(const Eigen::MatrixXd& all, const std::array<Eigen::MatrixXd, 2>& by_half,
                      EvalRow& row) const {
    row.fid = frechet_distance(all, reference_);
    row.fid_shrunk = frechet_distance(all, reference_, true);
    for (int h = 0; h < 2; ++h) {
      row.fid_cross += 0.5 * frechet_distance(by_half[h], half_reference_[1 - h]);
      row.fid_cross_shrunk += 0.5 * frechet_distance(by_half[h], half_reference_[1 - h], true);
    }
  }

  const ModelGeometry& model_;
  std::vector<Landmarks> content_, style_;
  std::vector<int> half_;
  std::vector<Eigen::VectorXd> content_rows_;
  std::vector<Eigen::VectorXd> linear_offsets_;  // [content * styles + style]
  Eigen::MatrixXd reference_, half_reference_[2];
};

}  // namespace

EvalTable evaluate_translation(const std::vector<EvalModel>& models,
                               const std::vector<LandmarkSample>& photos,
                               const std::vector<LandmarkSample>& art) {
  if (models.empty()) throw Error(ErrorCode::kInvalidArgument, "no model to evaluate");
  const ModelGeometry reference = read_model_geometry(models[0].dir / kModelJson);
  const nlohmann::json& split = reference.metadata.at("split");
  for (const EvalModel& m : models) {
    const nlohmann::json other = read_model_geometry(m.dir / kModelJson).metadata.at("split");
    if (other.at("photo_held_out") != split.at("photo_held_out") ||
        other.at("art_held_out") != split.at("art_held_out")) {
      throw Error(ErrorCode::kInvalidArgument,
                  "model " + m.dir.string() + " was trained with another held-out split");
    }
  }
  const std::vector<Landmarks> content = pick(photos, split.at("photo_held_out"), "photo");
  std::vector<Landmarks> style = pick(art, split.at("art_held_out"), "art");
  const std::set<std::string> held(split.at("art_held_out").begin(),
                                   split.at("art_held_out").end());
  // Mirror images are as much real art as the originals: they double the tiny reference set.
  // A set and its mirror image share a half, so no half sees the other's caricatures.
  const size_t originals = style.size();
  std::vector<int> half;
  for (size_t i = 0; i < originals; ++i) half.push_back(int(i % 2));
  for (size_t i = 0; i < originals; ++i) {
    style.push_back(face::mirror_landmarks(style[i]));
    half.push_back(half[i]);
  }
  if (content.size() < 2 || originals < 4) {
    throw Error(ErrorCode::kInvalidArgument, "the held-out split is too small to evaluate");
  }
  std::vector<Landmarks> train_art;
  for (const LandmarkSample& s : art) {
    if (!held.count(s.id)) {
      train_art.push_back(s.points);
      train_art.push_back(face::mirror_landmarks(s.points));
    }
  }

  const LandmarkTranslator first(models[0].dir);
  const Translate linear = [&first](const Landmarks& x, const Landmarks& y) {
    return first.translate_linear(x, y);
  };
  const Protocol protocol(reference, content, style, half, linear);
  EvalTable table;
  table.photos = content.size();
  table.art = style.size();
  table.art_train = train_art.size();
  table.half = protocol.half_size();
  table.reference_rank = covariance_rank(protocol.reference());
  table.pca_explained = reference.pca.explained;
  if (train_art.size() >= 2) {
    table.rows.push_back(protocol.real_art_row("real training art (reference)", train_art));
  }
  table.rows.push_back(protocol.row("copy the style (l_z = l_y)",
                                    [](const Landmarks&, const Landmarks& y) { return y; }));
  table.rows.push_back(protocol.row("no translation (l_z = l_x)",
                                    [](const Landmarks& x, const Landmarks&) { return x; }));
  table.rows.push_back(protocol.row("linear (l_x + aligned l_y - mean face)", linear));
  for (const EvalModel& m : models) {
    const LandmarkTranslator translator(m.dir);
    table.rows.push_back(
        protocol.row(m.name, [&translator](const Landmarks& x, const Landmarks& y) {
          return translator.translate(x, y);
        }));
  }
  return table;
}

}  // namespace p3d::translation
