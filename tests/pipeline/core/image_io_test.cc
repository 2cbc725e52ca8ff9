#include "pipeline/core/image_io.h"

#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "proto/error.h"

namespace p3d::core {
namespace {

std::string encode(const cv::Mat& image, const std::string& ext) {
  std::vector<uchar> bytes;
  EXPECT_TRUE(cv::imencode(ext, image, bytes));
  return {bytes.begin(), bytes.end()};
}

cv::Mat gradient(int width, int height) {
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) image.at<cv::Vec3b>(y, x) = cv::Vec3b(x % 256, y % 256, 128);
  }
  return image;
}

ErrorCode code_of(const std::string& bytes, const ImageLimits& limits = {}) {
  try {
    decode_image(bytes, "test image", limits);
  } catch (const Error& e) {
    return e.code();
  }
  ADD_FAILURE() << "no error";
  return ErrorCode::kInternal;
}

TEST(ImageIo, HeaderSizesFromEveryFormat) {
  const cv::Mat image = gradient(123, 77);
  for (const auto& [ext, type] : std::vector<std::pair<std::string, ImageType>>{
           {".jpg", ImageType::kJpeg}, {".png", ImageType::kPng}, {".webp", ImageType::kWebp}}) {
    const std::string bytes = encode(image, ext);
    EXPECT_EQ(sniff_image_type(bytes), type) << ext;
    const auto header = read_image_header(bytes);
    ASSERT_TRUE(header) << ext;
    EXPECT_EQ(header->width, 123) << ext;
    EXPECT_EQ(header->height, 77) << ext;
    const cv::Mat decoded = decode_image(bytes, "test image");
    EXPECT_EQ(decoded.cols, 123);
    EXPECT_EQ(decoded.type(), CV_8UC3);
  }
}

TEST(ImageIo, LosslessWebpRoundTrip) {
  const cv::Mat image = gradient(64, 48);
  const std::vector<int> lossless = {cv::IMWRITE_WEBP_QUALITY, 101};
  std::vector<uchar> bytes;
  ASSERT_TRUE(cv::imencode(".webp", image, bytes, lossless));
  const std::string data(bytes.begin(), bytes.end());
  const auto header = read_image_header(data);
  ASSERT_TRUE(header);
  EXPECT_EQ(header->width, 64);
  EXPECT_EQ(header->height, 48);
  EXPECT_EQ(cv::norm(decode_image(data, "webp"), image, cv::NORM_INF), 0.0);
}

TEST(ImageIo, RejectsWhatIsNotAnImage) {
  EXPECT_EQ(code_of(""), ErrorCode::kInvalidImage);
  EXPECT_EQ(code_of("GIF89a this is not supported"), ErrorCode::kInvalidImage);
  EXPECT_EQ(code_of("{\"json\": true}"), ErrorCode::kInvalidImage);
}

TEST(ImageIo, RejectsTruncatedAndCorruptData) {
  const std::string png = encode(gradient(100, 100), ".png");
  EXPECT_EQ(code_of(png.substr(0, 40)), ErrorCode::kInvalidImage);
  std::string jpeg = encode(gradient(100, 100), ".jpg");
  EXPECT_EQ(code_of(jpeg.substr(0, 20)), ErrorCode::kInvalidImage);
}

// Found by fuzz target `image`: a WebP header that libwebp refuses, with "DICM" at byte 128, went
// on to OpenCV's DICOM decoder, whose library aborts the process on it.
TEST(ImageIo, AWebpThatFallsThroughToTheDicomDecoderIsRefused) {
  const std::string data =
      read_file_bytes(std::filesystem::path(P3D_SOURCE_DIR) / "tests" / "fuzz" / "corpus" /
                          "image" / "found_webp_dicom_fallthrough",
                      "finding");
  ASSERT_EQ(data.substr(128, 4), "DICM");
  EXPECT_EQ(code_of(data), ErrorCode::kInvalidImage);
}

// Found by the soak test: libjpeg decodes a cut or garbled JPEG with a warning (grey where data
// is missing), so such uploads were accepted. The marker walk refuses them.
TEST(ImageIo, RejectsJpegsThatDoNotReachTheirEndIntact) {
  const std::string jpeg = encode(gradient(100, 100), ".jpg");
  EXPECT_EQ(decode_image(jpeg, "whole").cols, 100);
  EXPECT_EQ(decode_image(jpeg + "trailing bytes after EOI", "trailing").cols, 100);
  const std::vector<int> progressive = {cv::IMWRITE_JPEG_PROGRESSIVE, 1};
  std::vector<uchar> p;
  ASSERT_TRUE(cv::imencode(".jpg", gradient(100, 100), p, progressive));
  EXPECT_EQ(decode_image(std::string(p.begin(), p.end()), "progressive").cols, 100);

  EXPECT_EQ(code_of(jpeg.substr(0, jpeg.size() / 2)), ErrorCode::kInvalidImage);
  EXPECT_EQ(code_of(jpeg.substr(0, jpeg.size() - 2)), ErrorCode::kInvalidImage);  // no EOI
  // The headers of a real JPEG, then foreign bytes with a marker that cannot be in a scan.
  const size_t scan = jpeg.find("\xFF\xDA");
  ASSERT_NE(scan, std::string::npos);
  std::string garbled = jpeg.substr(0, scan + 20) + std::string(64, 'x') + "\xFF\x3A" +
                        std::string(64, 'y') + "\xFF\xD9";
  EXPECT_EQ(code_of(garbled), ErrorCode::kInvalidImage);
  try {
    decode_image(jpeg.substr(0, 600), "content image");
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("content image is truncated or corrupt"),
              std::string::npos)
        << e.what();
  }
}

TEST(ImageIo, PixelLimitIsCheckedBeforeDecoding) {
  // A PNG header claiming 100000 x 100000 pixels with no data behind it: rejected on size,
  // which proves the check happens before any decoding is attempted.
  std::string png = encode(gradient(40, 40), ".png");
  auto put32 = [&](size_t at, uint32_t v) {
    for (int i = 0; i < 4; ++i) png[at + i] = char(v >> (24 - 8 * i));
  };
  put32(16, 100000);
  put32(20, 100000);
  EXPECT_EQ(code_of(png), ErrorCode::kImageTooLarge);
  ImageLimits small;
  small.max_pixels = 1000;
  EXPECT_EQ(code_of(encode(gradient(40, 40), ".jpg"), small), ErrorCode::kImageTooLarge);
  small = {};
  small.max_bytes = 100;
  EXPECT_EQ(code_of(encode(gradient(40, 40), ".png"), small), ErrorCode::kImageTooLarge);
}

TEST(ImageIo, TinyImagesAreRejected) {
  EXPECT_EQ(code_of(encode(gradient(20, 200), ".png")), ErrorCode::kInvalidImage);
}

TEST(ImageIo, ErrorMessageNamesTheImage) {
  try {
    decode_image("nope", "style image");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("style image"), std::string::npos);
  }
}

}  // namespace
}  // namespace p3d::core
