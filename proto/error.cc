#include "proto/error.h"

namespace p3d {

const char* error_code_name(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidArgument:
      return "invalid_argument";
    case ErrorCode::kInvalidImage:
      return "invalid_image";
    case ErrorCode::kImageTooLarge:
      return "image_too_large";
    case ErrorCode::kNoFace:
      return "no_face";
    case ErrorCode::kFaceTooSmall:
      return "face_too_small";
    case ErrorCode::kAssetMissing:
      return "asset_missing";
    case ErrorCode::kCanceled:
      return "canceled";
    case ErrorCode::kInternal:
      return "internal";
    case ErrorCode::kNotFound:
      return "not_found";
    case ErrorCode::kUnauthenticated:
      return "unauthenticated";
    case ErrorCode::kPayloadTooLarge:
      return "payload_too_large";
    case ErrorCode::kUnsupportedMediaType:
      return "unsupported_media_type";
    case ErrorCode::kQueueFull:
      return "queue_full";
    case ErrorCode::kUnavailable:
      return "unavailable";
    case ErrorCode::kInterrupted:
      return "interrupted";
    case ErrorCode::kBadRequest:
      return "bad_request";
    case ErrorCode::kInvalidVideo:
      return "invalid_video";
    case ErrorCode::kVideoTooLarge:
      return "video_too_large";
    case ErrorCode::kConflict:
      return "conflict";
  }
  return "internal";
}

}  // namespace p3d
