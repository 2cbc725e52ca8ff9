#pragma once
// Errors on the wire: every failure is a p3d::Error, answered as application/problem+json.

#include <string>

#include "proto/error.h"
#include "proto/job_resource.h"

namespace httplib {
struct Response;
}

namespace p3d::server {

// The one mapping between error codes and HTTP statuses.
int http_status(ErrorCode code);
// For errors httplib answers by itself (unknown route, body too large): the code of a status.
ErrorCode error_code_for_status(int status);

// The problem for `error`; `field` is taken from a message of the form "field: ...".
Problem problem_of(const Error& error);
// `status` > 0 replaces the code's own (httplib's refusals keep the status httplib chose).
void send_problem(httplib::Response& res, const Error& error, int status = 0);

}  // namespace p3d::server
