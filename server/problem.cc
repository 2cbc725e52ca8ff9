#include "server/problem.h"

#include <httplib.h>

#include <regex>
#include <utility>

namespace p3d::server {
namespace {

constexpr std::pair<ErrorCode, int> kStatuses[] = {
    {ErrorCode::kInvalidArgument, 422}, {ErrorCode::kInvalidImage, 422},
    {ErrorCode::kImageTooLarge, 413},   {ErrorCode::kNoFace, 422},
    {ErrorCode::kFaceTooSmall, 422},    {ErrorCode::kAssetMissing, 503},
    {ErrorCode::kCanceled, 409},        {ErrorCode::kInternal, 500},
    {ErrorCode::kNotFound, 404},        {ErrorCode::kUnauthenticated, 401},
    {ErrorCode::kPayloadTooLarge, 413}, {ErrorCode::kUnsupportedMediaType, 415},
    {ErrorCode::kQueueFull, 429},       {ErrorCode::kUnavailable, 503},
    {ErrorCode::kInterrupted, 500},     {ErrorCode::kBadRequest, 400},
    {ErrorCode::kInvalidVideo, 422},    {ErrorCode::kVideoTooLarge, 413},
    {ErrorCode::kConflict, 409},
};

}  // namespace

int http_status(ErrorCode code) {
  for (const auto& [c, status] : kStatuses) {
    if (c == code) return status;
  }
  return 500;
}

ErrorCode error_code_for_status(int status) {
  // Service-level codes first: httplib's own errors are about the request, not the pipeline.
  for (ErrorCode c : {ErrorCode::kNotFound, ErrorCode::kPayloadTooLarge,
                      ErrorCode::kUnsupportedMediaType, ErrorCode::kUnavailable}) {
    if (http_status(c) == status) return c;
  }
  return status < 500 ? ErrorCode::kBadRequest : ErrorCode::kInternal;
}

Problem problem_of(const Error& error) {
  static const std::regex field(R"(^([A-Za-z_][A-Za-z0-9_.\[\]-]*): )");
  Problem p{http_status(error.code()), error_code_name(error.code()), error.what(), ""};
  std::cmatch m;
  if (std::regex_search(error.what(), m, field)) p.field = m[1];
  return p;
}

void send_problem(httplib::Response& res, const Error& error, int status) {
  Problem p = problem_of(error);
  if (status > 0) p.status = status;
  res.status = p.status;
  // The detail may quote client bytes (a path, a part name) that are not UTF-8.
  res.set_content(problem_to_json(p).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace),
                  "application/problem+json");
}

}  // namespace p3d::server
