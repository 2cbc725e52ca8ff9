#include "pipeline/translation/trainer.h"

#include <algorithm>
#include <chrono>
#include <numeric>
#include <random>

#include "pipeline/face/mirror.h"
#include "pipeline/translation/model_files.h"
#include "pipeline/translation/network.h"
#include "proto/error.h"

namespace p3d::translation {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct Split {
  std::vector<LandmarkSample> train, held_out;
};

Split split_samples(const std::vector<LandmarkSample>& samples, size_t held_out,
                    std::mt19937_64& rng) {
  std::vector<size_t> order(samples.size());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  Split split;
  for (size_t i = 0; i < order.size(); ++i) {
    (i < held_out ? split.held_out : split.train).push_back(samples[order[i]]);
  }
  return split;
}

std::vector<std::string> ids_of(const std::vector<LandmarkSample>& samples) {
  std::vector<std::string> ids;
  for (const LandmarkSample& s : samples) ids.push_back(s.id);
  std::sort(ids.begin(), ids.end());
  return ids;
}

Landmarks mean_of(const std::vector<Landmarks>& sets) {
  Landmarks mean(kLandmarkCount, Point2{0.0, 0.0});
  for (const Landmarks& set : sets) {
    for (int i = 0; i < kLandmarkCount; ++i) {
      mean[i][0] += set[i][0] / double(sets.size());
      mean[i][1] += set[i][1] / double(sets.size());
    }
  }
  return mean;
}

// Flip with probability 1/2, jitter every coordinate, align, project: one training sample.
class Augmenter {
 public:
  Augmenter(const ModelGeometry& model, double jitter_px) : model_(model), jitter_(jitter_px) {}

  Eigen::VectorXd sample(const Landmarks& frame_points, std::mt19937_64& rng) const {
    Landmarks points =
        std::bernoulli_distribution(0.5)(rng) ? face::mirror_landmarks(frame_points) : frame_points;
    std::uniform_real_distribution<double> jitter(-jitter_, jitter_);
    for (Point2& p : points) {
      p[0] += jitter(rng);
      p[1] += jitter(rng);
    }
    return model_.encode(model_.align(points));
  }

  // A [n, 32] batch; with `labels`, also the style class of each augmented sample.
  torch::Tensor batch(const std::vector<const Landmarks*>& sets, std::mt19937_64& rng,
                      std::vector<int64_t>* labels = nullptr) const {
    torch::Tensor out = torch::empty({int64_t(sets.size()), kPcaDim});
    auto access = out.accessor<float, 2>();
    if (labels) labels->clear();
    for (size_t i = 0; i < sets.size(); ++i) {
      const Eigen::VectorXd coefficients = sample(*sets[i], rng);
      for (int j = 0; j < kPcaDim; ++j) access[i][j] = float(coefficients[j]);
      if (labels) labels->push_back(model_.classes.nearest(coefficients));
    }
    return out;
  }

 private:
  const ModelGeometry& model_;
  double jitter_;
};

torch::optim::Adam make_adam(std::vector<torch::Tensor> parameters, double lr) {
  return torch::optim::Adam(std::move(parameters),
                            torch::optim::AdamOptions(lr).betas({0.5, 0.999}).weight_decay(1e-4));
}

// The authors' schedule (450 + 350 epochs): full rate for 9/16 of the epochs, then linear
// decay towards 0.
double scheduled_rate(double base, int epoch, int epochs) {
  const int constant = (epochs * 9 + 8) / 16;
  if (epoch < constant) return base;
  return base * (1.0 - double(epoch - constant + 1) / double(epochs - constant + 1));
}

void set_rate(torch::optim::Adam& optimiser, double lr) {
  for (auto& group : optimiser.param_groups()) {
    static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
  }
}

torch::Tensor kl_to_standard_normal(const StyleCode& code) {
  return 0.5 * (code.mean.pow(2) + code.log_var.exp() - 1.0 - code.log_var).mean();
}

}  // namespace

TrainResult train_translation_model(const TrainData& data, const TrainOptions& options,
                                    const fs::path& out_dir,
                                    const std::function<void(const EpochReport&)>& progress) {
  const auto start = std::chrono::steady_clock::now();
  const auto elapsed = [&start] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  for (const LandmarkSample& s : data.photos) validate_landmarks(s.points, s.id);
  for (const LandmarkSample& s : data.art) validate_landmarks(s.points, s.id);
  const size_t photo_held = size_t(std::lround(options.photo_holdout * double(data.photos.size())));
  const size_t art_held = size_t(std::max(0, options.art_holdout));
  if (data.photos.size() < photo_held + 8 || data.art.size() < art_held + 2) {
    throw Error(ErrorCode::kInvalidArgument,
                "too little landmark data: need at least 8 training photos and 2 training art "
                "samples after the held-out split");
  }
  if (options.batch < 2 || options.epochs_a < 1 || options.epochs_b < 1) {
    throw Error(ErrorCode::kInvalidArgument, "batch must be >= 2 and epochs >= 1");
  }
  torch::set_num_threads(std::max(1, options.threads));
  torch::manual_seed(options.seed);
  std::mt19937_64 rng(options.seed);
  const Split photos = split_samples(data.photos, photo_held, rng);
  const Split art = split_samples(data.art, art_held, rng);

  // Mean face: the similarity-normalised photo average fixes the three anchors; every
  // photo aligned onto them, averaged.
  std::vector<Landmarks> photo_frame, art_frame;
  for (const LandmarkSample& s : photos.train) photo_frame.push_back(to_training_frame(s.points));
  for (const LandmarkSample& s : art.train) art_frame.push_back(to_training_frame(s.points));
  ModelGeometry model;
  model.anchors = anchor_points(mean_of(photo_frame));
  std::vector<Landmarks> photo_aligned;
  for (const Landmarks& p : photo_frame) photo_aligned.push_back(model.align(p));
  model.mean_face = mean_of(photo_aligned);
  model.anchors = anchor_points(model.mean_face);

  // Synthetic exaggerations: aligned training photo, its offset from the mean face scaled by
  // a gain drawn uniformly in [min, max]. They join the art training set only.
  std::uniform_int_distribution<size_t> pick_photo(0, photo_aligned.size() - 1);
  std::uniform_real_distribution<double> pick_gain(options.synthetic_gain_min,
                                                   options.synthetic_gain_max);
  for (int i = 0; i < options.synthetic_art; ++i) {
    const Landmarks& base = photo_aligned[pick_photo(rng)];
    const double gain = pick_gain(rng);
    Landmarks exaggerated(kLandmarkCount);
    for (int j = 0; j < kLandmarkCount; ++j) {
      for (int a = 0; a < 2; ++a) {
        exaggerated[j][a] = model.mean_face[j][a] + gain * (base[j][a] - model.mean_face[j][a]);
      }
    }
    art_frame.push_back(exaggerated);
  }

  // One PCA over both domains (each set and its mirror image, aligned).
  std::vector<Eigen::VectorXd> rows;
  std::vector<Eigen::VectorXd> art_rows;
  for (const Landmarks& p : photo_frame) {
    rows.push_back(to_normalised_vector(model.align(p)));
    rows.push_back(to_normalised_vector(model.align(face::mirror_landmarks(p))));
  }
  for (const Landmarks& p : art_frame) {
    art_rows.push_back(to_normalised_vector(model.align(p)));
    art_rows.push_back(to_normalised_vector(model.align(face::mirror_landmarks(p))));
  }
  rows.insert(rows.end(), art_rows.begin(), art_rows.end());
  Eigen::MatrixXd all(rows.size(), 2 * kLandmarkCount);
  for (size_t i = 0; i < rows.size(); ++i) all.row(i) = rows[i].transpose();
  model.pca = fit_pca(all, kPcaDim);

  const int art_samples = int(art_frame.size());
  const int classes =
      options.classes > 0 ? options.classes : std::min(25, std::max(2, art_samples / 5));
  if (classes > 2 * art_samples) {
    throw Error(ErrorCode::kInvalidArgument, "more style classes than art samples");
  }
  Eigen::MatrixXd art_coefficients(art_rows.size(), kPcaDim);
  for (size_t i = 0; i < art_rows.size(); ++i) {
    art_coefficients.row(i) = model.pca.project(art_rows[i]).transpose();
  }
  model.classes = fit_kmeans(art_coefficients, classes, options.seed);
  std::vector<int> class_sizes(classes, 0);
  for (Eigen::Index i = 0; i < art_coefficients.rows(); ++i) {
    ++class_sizes[model.classes.nearest(art_coefficients.row(i).transpose())];
  }

  TranslationNet net(classes, options.preserve_signal_init);
  const Augmenter augmenter(model, options.jitter_px);
  TrainResult result;
  result.classes = classes;
  const size_t batch = size_t(options.batch);
  std::vector<size_t> order(photo_frame.size());
  std::iota(order.begin(), order.end(), 0);
  const auto photo_batches = [&] {
    std::shuffle(order.begin(), order.end(), rng);
    std::vector<std::vector<const Landmarks*>> batches;
    for (size_t first = 0; first + batch <= order.size() || first == 0; first += batch) {
      std::vector<const Landmarks*> sets;
      for (size_t i = first; i < std::min(order.size(), first + batch); ++i) {
        sets.push_back(&photo_frame[order[i]]);
      }
      batches.push_back(std::move(sets));
    }
    return batches;
  };

  // Stage A: photo auto-encoder (E_X, G_X), L1.
  torch::optim::Adam adam_a = make_adam(net->photo_parameters(), options.learning_rate);
  for (int epoch = 0; epoch < options.epochs_a; ++epoch) {
    set_rate(adam_a, scheduled_rate(options.learning_rate, epoch, options.epochs_a));
    EpochReport report{'A', epoch + 1, options.epochs_a};
    int steps = 0;
    for (const auto& sets : photo_batches()) {
      const torch::Tensor x = augmenter.batch(sets, rng);
      const torch::Tensor loss = torch::l1_loss(net->decode_photo(net->encode_photo(x)), x);
      adam_a.zero_grad();
      loss.backward();
      adam_a.step();
      report.reconstruction += loss.item<double>();
      ++steps;
    }
    report.reconstruction /= steps;
    report.seconds = elapsed();
    result.epochs.push_back(report);
    if (progress) progress(report);
  }

  // Stage B: the photo branch is frozen; the art branch learns with the six losses while the
  // least-squares discriminator and the style classifier learn on real art.
  for (torch::Tensor& p : net->photo_parameters()) p.set_requires_grad(false);
  torch::optim::Adam adam_g = make_adam(net->art_parameters(), options.learning_rate);
  torch::optim::Adam adam_d = make_adam(net->discriminator->parameters(), options.learning_rate);
  torch::optim::Adam adam_c = make_adam(net->classifier->parameters(), options.learning_rate);
  std::vector<torch::Tensor> average;
  for (const torch::Tensor& p : net->art_parameters()) average.push_back(p.detach().clone());
  std::uniform_int_distribution<size_t> pick_art(0, art_frame.size() - 1);
  std::vector<int64_t> labels;
  for (int epoch = 0; epoch < options.epochs_b; ++epoch) {
    const double lr = scheduled_rate(options.learning_rate, epoch, options.epochs_b);
    for (auto* adam : {&adam_g, &adam_d, &adam_c}) set_rate(*adam, lr);
    EpochReport report{'B', epoch + 1, options.epochs_b};
    int steps = 0;
    for (const auto& sets : photo_batches()) {
      std::vector<const Landmarks*> art_sets;
      for (size_t i = 0; i < sets.size(); ++i) art_sets.push_back(&art_frame[pick_art(rng)]);
      const torch::Tensor x = augmenter.batch(sets, rng);
      const torch::Tensor y = augmenter.batch(art_sets, rng, &labels);
      const torch::Tensor label = torch::tensor(labels, torch::kLong);

      const torch::Tensor c_x = net->encode_photo(x);
      const StyleCode code = net->encode_art_style(y);
      const torch::Tensor s_y =
          code.mean + torch::randn_like(code.mean) * (0.5 * code.log_var).exp();
      const torch::Tensor l_z = net->decode_art(c_x, s_y);

      const double sigma = options.instance_noise * (1.0 - double(epoch) / options.epochs_b);
      const auto noisy = [sigma](const torch::Tensor& t) {
        return sigma > 0 ? t + sigma * torch::randn_like(t) : t;
      };
      const torch::Tensor d_real = net->discriminator(noisy(y));
      const torch::Tensor d_fake = net->discriminator(noisy(l_z.detach()));
      const torch::Tensor d_loss = torch::mse_loss(d_real, torch::ones_like(d_real)) +
                                   torch::mse_loss(d_fake, torch::zeros_like(d_fake));
      const torch::Tensor c_loss = torch::nn::functional::cross_entropy(net->classifier(y), label);
      adam_d.zero_grad();
      adam_c.zero_grad();
      (d_loss + c_loss).backward();
      adam_d.step();
      adam_c.step();

      const torch::Tensor rec = torch::l1_loss(net->decode_art(net->encode_art_content(y), s_y), y);
      const torch::Tensor content = torch::l1_loss(net->encode_art_content(l_z), c_x);
      const torch::Tensor style = torch::l1_loss(net->encode_art_style(l_z).mean, s_y);
      const torch::Tensor kl = kl_to_standard_normal(code);
      const torch::Tensor d_out = net->discriminator(noisy(l_z));
      const torch::Tensor adv = torch::mse_loss(d_out, torch::ones_like(d_out));
      const torch::Tensor cls = torch::nn::functional::cross_entropy(net->classifier(l_z), label);
      const torch::Tensor total = rec + 0.5 * content + 5.0 * style + options.kl_weight * kl + adv +
                                  options.class_weight * cls;
      adam_g.zero_grad();
      total.backward();
      adam_g.step();
      {
        torch::NoGradGuard no_grad;
        const std::vector<torch::Tensor> current = net->art_parameters();
        for (size_t i = 0; i < average.size(); ++i) {
          average[i].mul_(options.generator_ema).add_(current[i], 1.0 - options.generator_ema);
        }
      }

      report.reconstruction += rec.item<double>();
      report.content += content.item<double>();
      report.style += style.item<double>();
      report.kl += kl.item<double>();
      report.adversarial += adv.item<double>();
      report.classification += cls.item<double>();
      report.discriminator += d_loss.item<double>();
      report.classifier += c_loss.item<double>();
      ++steps;
    }
    for (double* v :
         {&report.reconstruction, &report.content, &report.style, &report.kl, &report.adversarial,
          &report.classification, &report.discriminator, &report.classifier}) {
      *v /= steps;
    }
    report.seconds = elapsed();
    result.epochs.push_back(report);
    if (progress) progress(report);
  }
  {
    torch::NoGradGuard no_grad;
    const std::vector<torch::Tensor> current = net->art_parameters();
    for (size_t i = 0; i < average.size(); ++i) current[i].copy_(average[i]);
  }
  result.seconds = elapsed();

  const EpochReport& last_a = result.epochs[options.epochs_a - 1];
  const EpochReport& last_b = result.epochs.back();
  model.metadata = {
      {"sources", data.sources},
      {"seed", options.seed},
      {"split",
       {{"photo_train", photos.train.size()},
        {"art_train_real", art.train.size()},
        {"photo_held_out", ids_of(photos.held_out)},
        {"art_held_out", ids_of(art.held_out)}}},
      {"synthetic_art",
       {{"count", options.synthetic_art},
        {"method", "aligned training photo, offset from the mean face times a gain U[min, max]"},
        {"gain_min", options.synthetic_gain_min},
        {"gain_max", options.synthetic_gain_max}}},
      {"options",
       {{"epochs_a", options.epochs_a},
        {"epochs_b", options.epochs_b},
        {"batch", options.batch},
        {"learning_rate", options.learning_rate},
        {"class_weight", options.class_weight},
        {"kl_weight", options.kl_weight},
        {"instance_noise", options.instance_noise},
        {"preserve_signal_init", options.preserve_signal_init},
        {"generator_ema", options.generator_ema},
        {"jitter_px", options.jitter_px},
        {"threads", options.threads}}},
      {"pca_explained", model.pca.explained},
      {"classes", classes},
      {"class_sizes", class_sizes},
      // No wall-clock time here: the same seed must give byte-identical files.
      {"final_losses",
       {{"stage_a_reconstruction", last_a.reconstruction},
        {"stage_b_reconstruction", last_b.reconstruction},
        {"stage_b_content", last_b.content},
        {"stage_b_style", last_b.style},
        {"stage_b_kl", last_b.kl},
        {"stage_b_adversarial", last_b.adversarial},
        {"stage_b_class", last_b.classification}}},
  };
  fs::create_directories(out_dir);
  write_model_geometry(out_dir / kModelJson, model);
  torch::save(net, (out_dir / kWeightsFile).string());
  return result;
}

}  // namespace p3d::translation
