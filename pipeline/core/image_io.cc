#include "pipeline/core/image_io.h"

#include <algorithm>
#include <fstream>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "proto/error.h"

namespace p3d::core {
namespace {

uint32_t be16(std::string_view b, size_t at) {
  return uint32_t(uint8_t(b[at])) << 8 | uint8_t(b[at + 1]);
}
uint32_t be32(std::string_view b, size_t at) {
  return be16(b, at) << 16 | be16(b, at + 2);
}
uint32_t le16(std::string_view b, size_t at) {
  return uint32_t(uint8_t(b[at + 1])) << 8 | uint8_t(b[at]);
}
uint32_t le24(std::string_view b, size_t at) {
  return le16(b, at) | uint32_t(uint8_t(b[at + 2])) << 16;
}

// One walk over a JPEG's segments and entropy-coded scans: the size from the first frame
// header, and whether the data reaches its end-of-image marker intact. libjpeg only warns about
// a truncated or garbled file and fills what is missing with grey, so decoding alone does not
// prove an upload whole.
struct JpegScan {
  std::optional<ImageHeader> header;
  bool complete = false;
};

JpegScan scan_jpeg(std::string_view b) {
  JpegScan scan;
  size_t at = 2;  // after SOI
  bool in_scan = false;
  while (at + 1 < b.size()) {
    if (in_scan) {
      // In a scan 0xFF is followed by 0x00 (a stuffed byte), a restart marker or fill bytes;
      // any other marker ends the scan.
      const size_t ff = b.find('\xFF', at);
      if (ff == std::string_view::npos || ff + 1 >= b.size()) return scan;
      const uint8_t next = uint8_t(b[ff + 1]);
      if (next == 0x00 || (next >= 0xD0 && next <= 0xD7) || next == 0xFF) {
        at = ff + (next == 0xFF ? 1 : 2);
        continue;
      }
      in_scan = false;
      at = ff;
      continue;
    }
    if (uint8_t(b[at]) != 0xFF) return scan;
    const uint8_t marker = uint8_t(b[at + 1]);
    if (marker == 0xFF) {  // fill byte
      ++at;
      continue;
    }
    if (marker == 0xD9) {
      scan.complete = scan.header.has_value();
      return scan;
    }
    if (marker < 0xC0 && marker != 0x01) return scan;  // reserved: not a JPEG marker
    if (marker == 0xD8 || (marker >= 0xD0 && marker <= 0xD7) || marker == 0x01) {
      at += 2;
      continue;
    }
    if (at + 4 > b.size()) return scan;
    const size_t length = be16(b, at + 2);
    if (length < 2 || at + 2 + length > b.size()) {
      // A frame header may still be read from a file cut after it (the size check comes first).
      if (!scan.header && at + 9 <= b.size() && marker >= 0xC0 && marker <= 0xCF &&
          marker != 0xC4 && marker != 0xC8 && marker != 0xCC) {
        scan.header = ImageHeader{ImageType::kJpeg, int(be16(b, at + 7)), int(be16(b, at + 5))};
      }
      return scan;
    }
    const bool start_of_frame =
        marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (start_of_frame && !scan.header && length >= 7) {
      scan.header = ImageHeader{ImageType::kJpeg, int(be16(b, at + 7)), int(be16(b, at + 5))};
    }
    at += 2 + length;
    if (marker == 0xDA) in_scan = true;  // SOS: its header, then entropy-coded data
  }
  return scan;
}

std::optional<ImageHeader> webp_header(std::string_view b) {
  if (b.size() < 30) return std::nullopt;
  const std::string_view chunk = b.substr(12, 4);
  if (chunk == "VP8X")
    return ImageHeader{ImageType::kWebp, int(le24(b, 24) + 1), int(le24(b, 27) + 1)};
  if (chunk == "VP8L") {
    const uint32_t bits = le16(b, 21) | uint32_t(le16(b, 23)) << 16;
    return ImageHeader{ImageType::kWebp, int((bits & 0x3FFF) + 1),
                       int(((bits >> 14) & 0x3FFF) + 1)};
  }
  if (chunk == "VP8 ") {
    return ImageHeader{ImageType::kWebp, int(le16(b, 26) & 0x3FFF), int(le16(b, 28) & 0x3FFF)};
  }
  return std::nullopt;
}

}  // namespace

ImageType sniff_image_type(std::string_view b) {
  if (b.size() >= 3 && uint8_t(b[0]) == 0xFF && uint8_t(b[1]) == 0xD8 && uint8_t(b[2]) == 0xFF) {
    return ImageType::kJpeg;
  }
  if (b.size() >= 8 && b.substr(0, 8) == std::string_view("\x89PNG\r\n\x1a\n", 8)) {
    return ImageType::kPng;
  }
  if (b.size() >= 12 && b.substr(0, 4) == "RIFF" && b.substr(8, 4) == "WEBP") {
    return ImageType::kWebp;
  }
  return ImageType::kUnknown;
}

const char* image_type_name(ImageType type) {
  switch (type) {
    case ImageType::kJpeg:
      return "jpeg";
    case ImageType::kPng:
      return "png";
    case ImageType::kWebp:
      return "webp";
    case ImageType::kUnknown:
      break;
  }
  return "unknown";
}

std::string image_mime_type(ImageType type) {
  return type == ImageType::kUnknown ? "application/octet-stream"
                                     : std::string("image/") + image_type_name(type);
}

std::optional<ImageHeader> read_image_header(std::string_view bytes) {
  switch (sniff_image_type(bytes)) {
    case ImageType::kJpeg:
      return scan_jpeg(bytes).header;
    case ImageType::kPng:
      if (bytes.size() < 24 || bytes.substr(12, 4) != "IHDR") return std::nullopt;
      return ImageHeader{ImageType::kPng, int(be32(bytes, 16)), int(be32(bytes, 20))};
    case ImageType::kWebp:
      return webp_header(bytes);
    case ImageType::kUnknown:
      break;
  }
  return std::nullopt;
}

cv::Mat decode_image(std::string_view bytes, const std::string& label, const ImageLimits& limits) {
  if (bytes.empty()) throw Error(ErrorCode::kInvalidImage, label + " is empty");
  if (bytes.size() > limits.max_bytes) {
    throw Error(ErrorCode::kImageTooLarge, label + " is " + std::to_string(bytes.size()) +
                                               " bytes; the limit is " +
                                               std::to_string(limits.max_bytes));
  }
  if (sniff_image_type(bytes) == ImageType::kUnknown) {
    throw Error(ErrorCode::kInvalidImage, label + " is not a JPEG, PNG or WebP image");
  }
  const std::optional<ImageHeader> header = read_image_header(bytes);
  if (!header || header->width <= 0 || header->height <= 0) {
    throw Error(ErrorCode::kInvalidImage,
                label + " has a corrupt " + image_type_name(sniff_image_type(bytes)) + " header");
  }
  const int64_t pixels = int64_t(header->width) * header->height;
  if (pixels > limits.max_pixels) {
    std::ostringstream msg;
    msg << label << " is " << header->width << "x" << header->height << " = " << pixels
        << " pixels; the limit is " << limits.max_pixels;
    throw Error(ErrorCode::kImageTooLarge, msg.str());
  }
  if (std::min(header->width, header->height) < limits.min_side) {
    throw Error(ErrorCode::kInvalidImage, label + " is " + std::to_string(header->width) + "x" +
                                              std::to_string(header->height) +
                                              "; each side must be at least " +
                                              std::to_string(limits.min_side) + " pixels");
  }
  if (header->type == ImageType::kJpeg && !scan_jpeg(bytes).complete) {
    throw Error(ErrorCode::kInvalidImage,
                label +
                    " is truncated or corrupt (its JPEG data does not reach the end-of-image "
                    "marker intact)");
  }
  // imdecode hands the bytes to the first of OpenCV's decoders whose signature they match, so a
  // WebP that libwebp refuses falls through to the others. GDCM (DICOM) claims "DICM" at byte
  // 128 and aborts the process on a malformed stream (an assert in the library; fuzz target
  // `image`). A JPEG or PNG is always claimed by its own decoder first.
  if (header->type == ImageType::kWebp && bytes.size() >= 132 && bytes.substr(128, 4) == "DICM") {
    throw Error(ErrorCode::kInvalidImage, label + " is a corrupt WebP image");
  }
  const cv::Mat buffer(1, int(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
  cv::Mat image;
  try {
    image = cv::imdecode(buffer, cv::IMREAD_COLOR);
  } catch (const cv::Exception&) {
    image.release();
  }
  if (image.empty())
    throw Error(ErrorCode::kInvalidImage, label + " could not be decoded (corrupt or truncated)");
  return image;
}

std::string read_file_bytes(const std::filesystem::path& path, const std::string& label) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(ErrorCode::kInvalidArgument, label + ": cannot read " + path.string());
  std::ostringstream content;
  content << in.rdbuf();
  return content.str();
}

cv::Mat read_image_file(const std::filesystem::path& path, const std::string& label,
                        const ImageLimits& limits) {
  return decode_image(read_file_bytes(path, label), label + " " + path.filename().string(), limits);
}

std::vector<std::filesystem::path> image_files_in(const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    throw Error(ErrorCode::kInvalidArgument, "missing data folder " + dir.string());
  }
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    const std::string ext = entry.path().extension().string();
    if (ext == ".jpg" || ext == ".jpeg" || ext == ".png") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace p3d::core
