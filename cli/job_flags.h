#pragma once
// The job-parameter flags that several commands share (stylize, eval): --preset, --seed,
// --style-weight, --content-weight, --scale, --iterations, --view-size, --texture-size,
// --content-landmarks, --style-landmarks, --portrait-guide-weight, --no-portrait, --no-bust. A
// command declares the ones it takes.

#include <string>
#include <utility>
#include <vector>

#include "cli/args.h"
#include "proto/job.h"

namespace p3d::cli {

// The given flags as job parameters, range-checked by the parser the service uses.
// Throws p3d::Error(kInvalidArgument) naming the bad flag or field.
JobParams job_params_from_flags(const Args& args);

// Every --pair CONTENT:STYLE value (eval, bench), in order. Throws p3d::Error(kInvalidArgument)
// for a value of another form.
std::vector<std::pair<std::string, std::string>> pair_flags(const Args& args);

}  // namespace p3d::cli
