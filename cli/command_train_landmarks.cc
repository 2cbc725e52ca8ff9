// `portrait3d train-landmarks`: trains the landmark translation network from landmark files.

#include <cstdio>
#include <iostream>

#include "cli/args.h"
#include "cli/command.h"
#include "pipeline/translation/landmark_translator.h"
#include "pipeline/translation/trainer.h"

namespace p3d::cli {
namespace {

namespace fs = std::filesystem;

void print_epoch(const translation::EpochReport& r) {
  char line[256];
  if (r.stage == 'A') {
    std::snprintf(line, sizeof line, "stage A epoch %3d/%d  L1 %.4f  %.1f s", r.epoch, r.epochs,
                  r.reconstruction, r.seconds);
  } else {
    std::snprintf(line, sizeof line,
                  "stage B epoch %3d/%d  rec %.4f content %.4f style %.4f kl %.4f adv %.4f "
                  "class %.4f | D %.4f CL %.4f  %.1f s",
                  r.epoch, r.epochs, r.reconstruction, r.content, r.style, r.kl, r.adversarial,
                  r.classification, r.discriminator, r.classifier, r.seconds);
  }
  std::cout << line << std::endl;
}

int run_train_landmarks(Args& args) {
  args.parse({"photo-landmarks", "art-landmarks", "out", "seed", "epochs", "batch", "class-weight",
              "kl-weight", "instance-noise", "generator-ema", "classes", "synthetic-art",
              "art-holdout", "photo-holdout", "jitter", "train-threads"},
             {"torch-init"});
  if (args.help()) {
    std::cout << "Flags (lists are comma-separated; defaults read ../shared/data/landmarks):\n"
                 "  --photo-landmarks F,..  300-W CSV files or 68-line 'x y' files/folders\n"
                 "  --art-landmarks F,..    art landmark files/folders (caricature/)\n"
                 "  --out DIR               model folder (default: the models/translation found)\n"
                 "  --seed N                seed of split, augmentation and weights (1)\n"
                 "  --epochs A,B            stage A and stage B epochs (10,60)\n"
                 "  --batch N (32)  --class-weight W (0.1; 0 = ablation)  --classes K (auto)\n"
                 "  --kl-weight W           weight of the style-code KL term (1)\n"
                 "  --instance-noise S      discriminator input noise std, annealed to 0 (3)\n"
                 "  --generator-ema D       decay of the saved weight average (0.99; 0 = last)\n"
                 "  --torch-init            torch's default init of the MLP stacks (ablation)\n"
                 "  --synthetic-art N       add N synthetic exaggerations of photos (0)\n"
                 "  --art-holdout N (10)  --photo-holdout F (0.1)  --jitter PX (4)\n"
                 "  --train-threads N       torch threads for training (1)\n";
    return 0;
  }
  args.expect_positionals(0, 0, "no positional arguments");
  translation::TrainOptions options;
  options.seed = uint64_t(args.int_or("seed", 1, 0, 1 << 30));
  if (const auto epochs = args.value("epochs")) {
    Args pair(
        {"--a", epochs->substr(0, epochs->find(',')), "--b",
         epochs->find(',') == std::string::npos ? "" : epochs->substr(epochs->find(',') + 1)});
    pair.parse({"a", "b"}, {});
    options.epochs_a = pair.int_or("a", options.epochs_a, 1, 100000);
    options.epochs_b = pair.int_or("b", options.epochs_b, 1, 100000);
  }
  options.batch = args.int_or("batch", options.batch, 2, 4096);
  options.class_weight = args.double_or("class-weight", options.class_weight, 0.0, 100.0);
  options.kl_weight = args.double_or("kl-weight", options.kl_weight, 0.0, 1000.0);
  options.instance_noise = args.double_or("instance-noise", options.instance_noise, 0.0, 100.0);
  options.generator_ema = args.double_or("generator-ema", options.generator_ema, 0.0, 0.9999);
  options.preserve_signal_init = !args.has("torch-init");
  options.classes = args.int_or("classes", 0, 0, 1000);
  options.synthetic_art = args.int_or("synthetic-art", 0, 0, 1000000);
  options.art_holdout = args.int_or("art-holdout", options.art_holdout, 0, 1000000);
  options.photo_holdout = args.double_or("photo-holdout", options.photo_holdout, 0.0, 0.9);
  options.jitter_px = args.double_or("jitter", options.jitter_px, 0.0, 64.0);
  options.threads = args.int_or("train-threads", options.threads, 1, 256);

  const translation::DefaultSources defaults =
      args.has("photo-landmarks") && args.has("art-landmarks")
          ? translation::DefaultSources{}
          : translation::default_landmark_sources();
  const std::vector<fs::path> photo_paths =
      args.has("photo-landmarks") ? translation::split_path_list(*args.value("photo-landmarks"))
                                  : defaults.photos;
  const std::vector<fs::path> art_paths =
      args.has("art-landmarks") ? translation::split_path_list(*args.value("art-landmarks"))
                                : defaults.art;
  const fs::path out = args.value_or("out", translation::default_model_dir().string());

  translation::TrainData data;
  std::vector<std::string> photo_info, art_info;
  data.photos = translation::read_landmark_sources(photo_paths, &photo_info);
  data.art = translation::read_landmark_sources(art_paths, &art_info);
  data.sources = {{"photos", photo_info}, {"art", art_info}};
  for (const std::string& line : photo_info) std::cout << "photos: " << line << "\n";
  for (const std::string& line : art_info) std::cout << "art:    " << line << "\n";
  const translation::TrainResult result =
      translation::train_translation_model(data, options, out, print_epoch);
  std::cout << "trained in " << result.seconds << " s, " << result.classes
            << " style classes; wrote " << out.string() << "\n";
  return 0;
}

P3D_COMMAND("train-landmarks",
            "train-landmarks [--photo-landmarks F,..] [--art-landmarks F,..] [--out DIR] "
            "[--seed N] [--epochs A,B] [--class-weight W] [--synthetic-art N]",
            "train the landmark translation network (stage A + stage B)", run_train_landmarks);

}  // namespace
}  // namespace p3d::cli
