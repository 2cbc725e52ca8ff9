#pragma once
// Where the tests find what set-up installed: the assets and models in the source tree unless
// the environment names others (ctest sets PORTRAIT3D_ASSETS_DIR), and the test photos
// (deploy/install_test_data.sh).

#include <cstdlib>
#include <filesystem>

namespace p3d::test {

// Set during static initialisation, before any test loads a model.
inline const bool kAssetEnvironment = [] {
  setenv("PORTRAIT3D_ASSETS_DIR", P3D_SOURCE_DIR "/assets", 0);
  setenv("PORTRAIT3D_MODELS_DIR", P3D_SOURCE_DIR "/models", 0);
  return true;
}();

inline const std::filesystem::path kTestPhotos = P3D_SOURCE_DIR "/.deps/test-photos";

}  // namespace p3d::test
