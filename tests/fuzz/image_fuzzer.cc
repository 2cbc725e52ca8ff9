// Image upload checks: type sniffing, header reading and decoding with the server's default
// limits. Properties: nothing but p3d::Error escapes, the header reader agrees with the sniffer,
// and a decoded image is 8-bit BGR with exactly the pixels its header promised (the pixel limit
// is enforced from the header, so a decoder that saw another size would bypass it).

#include <cstdint>
#include <cstdlib>
#include <string_view>

#include <opencv2/core.hpp>

#include "pipeline/core/image_io.h"
#include "proto/error.h"
#include "server/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace p3d;
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  const core::ImageType type = core::sniff_image_type(bytes);
  const auto header = core::read_image_header(bytes);
  if (header && header->type != type) std::abort();
  if (type == core::ImageType::kUnknown && header) std::abort();

  const core::ImageLimits limits = server::upload_image_limits(server::ServerConfig{});
  cv::Mat image;
  try {
    image = core::decode_image(bytes, "fuzz image", limits);
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kInvalidImage && e.code() != ErrorCode::kImageTooLarge) {
      std::abort();
    }
    return 0;
  }
  if (!header || image.type() != CV_8UC3) std::abort();
  // EXIF orientation may swap the sides; the pixel count may not change.
  if (int64_t(image.cols) * image.rows != int64_t(header->width) * header->height) std::abort();
  if (int64_t(image.cols) * image.rows > limits.max_pixels) std::abort();
  if (std::min(image.cols, image.rows) < limits.min_side) std::abort();
  return 0;
}
