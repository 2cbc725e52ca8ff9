#pragma once
// Error codes shared by the pipeline and the server. The codes are part of the wire contract
// (problem+json "code"): never rename one, only add.

#include <stdexcept>
#include <string>

namespace p3d {

enum class ErrorCode {
  kInvalidArgument,  // a parameter is out of range or malformed
  kInvalidImage,     // not an image, corrupt or truncated
  kImageTooLarge,    // too many pixels or bytes
  kNoFace,           // no face found in an image
  kFaceTooSmall,     // face below the minimum size
  kAssetMissing,     // a model file is missing or corrupt; run set-up
  kCanceled,         // the caller canceled the work
  kInternal,         // a bug or an unexpected failure
  // Service-level codes (the server answers them; the pipeline does not throw them).
  kNotFound,              // no such job or artifact (or not visible to this API key)
  kUnauthenticated,       // an API key is required and was missing or wrong
  kPayloadTooLarge,       // the request body is over the upload limit
  kUnsupportedMediaType,  // the request is not multipart/form-data
  kQueueFull,             // the job queue is full; retry later
  kUnavailable,           // shutting down, not ready, or too many event streams
  kInterrupted,           // a job was interrupted by server restarts too often
  kBadRequest,            // the HTTP request itself is malformed (httplib refused it)
  // Driving videos (reenactment).
  kInvalidVideo,   // not a video, corrupt, or undecodable
  kVideoTooLarge,  // too many bytes, frames, seconds or pixels
  kConflict,       // the job is not in a state that allows the request (e.g. not succeeded yet)
};

// Stable snake_case name, e.g. "no_face".
const char* error_code_name(ErrorCode code);

// The one exception type that crosses part boundaries.
class Error : public std::runtime_error {
 public:
  Error(ErrorCode code, const std::string& message) : std::runtime_error(message), code_(code) {}
  ErrorCode code() const { return code_; }

 private:
  ErrorCode code_;
};

}  // namespace p3d
