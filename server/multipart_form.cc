#include "server/multipart_form.h"

#include <algorithm>
#include <cctype>
#include <map>
#include <utility>

#include "proto/ascii.h"
#include "proto/error.h"

namespace p3d::server {
namespace {

constexpr size_t kMaxBoundary = 200;  // RFC 2046 allows 70; clients stay far below this
constexpr size_t kMaxParts = 64;  // the routes know four; this bounds the work on a hostile body
constexpr const char* kNoName = "a part has no Content-Disposition: form-data with a name";

[[noreturn]] void malformed(const std::string& why) {
  throw Error(ErrorCode::kBadRequest, "the multipart body is malformed: " + why);
}

std::string trim(const std::string& s) {
  const size_t first = s.find_first_not_of(" \t");
  if (first == std::string::npos) return "";
  return s.substr(first, s.find_last_not_of(" \t") - first + 1);
}

// The value of a header such as `form-data; name="content"; filename="a.jpg"`: its first token
// (lowercase) and its parameters (names lowercase). Quoted values may hold ';' and
// backslash-escaped characters.
struct HeaderValue {
  std::string token;
  std::map<std::string, std::string> params;
};

HeaderValue parse_header_value(const std::string& value) {
  HeaderValue out;
  size_t i = value.find(';');
  out.token = ascii_lower(trim(value.substr(0, i)));
  while (i != std::string::npos && i < value.size()) {
    ++i;  // past ';'
    const size_t eq = value.find_first_of("=;", i);
    if (eq == std::string::npos || value[eq] == ';') {  // a parameter without a value
      i = eq;
      continue;
    }
    const std::string name = ascii_lower(trim(value.substr(i, eq - i)));
    size_t j = value.find_first_not_of(" \t", eq + 1);
    std::string param;
    if (j != std::string::npos && value[j] == '"') {
      for (++j; j < value.size() && value[j] != '"'; ++j) {
        if (value[j] == '\\' && j + 1 < value.size()) ++j;
        param += value[j];
      }
      i = value.find(';', j);
    } else {
      i = value.find(';', eq + 1);
      param = trim(value.substr(eq + 1, i == std::string::npos ? std::string::npos : i - eq - 1));
    }
    out.params.emplace(name, param);
  }
  return out;
}

// A part's header lines (without the blank line that ends them) into `part`.
void parse_part_headers(const std::string& headers, FormPart& part) {
  bool form_data = false;
  size_t start = 0;
  while (start < headers.size()) {
    size_t end = headers.find("\r\n", start);
    if (end == std::string::npos) end = headers.size();
    const std::string line = headers.substr(start, end - start);
    start = end + 2;
    const size_t colon = line.find(':');
    if (colon == std::string::npos) malformed("a part's header line has no ':'");
    const std::string name = ascii_lower(trim(line.substr(0, colon)));
    const std::string value = trim(line.substr(colon + 1));
    if (name == "content-disposition") {
      const HeaderValue disposition = parse_header_value(value);
      form_data = disposition.token == "form-data";
      const auto field = disposition.params.find("name");
      if (field != disposition.params.end()) part.name = field->second;
      const auto file = disposition.params.find("filename");
      if (file != disposition.params.end()) part.filename = file->second;
    } else if (name == "content-type") {
      part.content_type = value;
    }
  }
  if (!form_data || part.name.empty()) malformed(kNoName);
}

}  // namespace

bool MultipartForm::is_form_data(const std::string& content_type) {
  return parse_header_value(content_type).token == "multipart/form-data";
}

std::string MultipartForm::boundary_of(const std::string& content_type) {
  const HeaderValue value = parse_header_value(content_type);
  if (value.token != "multipart/form-data") return "";
  const auto found = value.params.find("boundary");
  if (found == value.params.end()) return "";
  const std::string& boundary = found->second;
  if (boundary.empty() || boundary.size() > kMaxBoundary) return "";
  for (unsigned char c : boundary) {
    if (c < 0x20 || c > 0x7e) return "";
  }
  return boundary;
}

MultipartForm MultipartForm::parse(const std::string& content_type, const std::string& body) {
  const std::string boundary = boundary_of(content_type);
  if (boundary.empty()) {
    throw Error(ErrorCode::kBadRequest,
                "the Content-Type multipart/form-data has no valid boundary parameter");
  }
  const std::string delimiter = "\r\n--" + boundary;  // every delimiter but a leading one

  // The first delimiter line: at the very start, or after a preamble.
  size_t pos = 0;
  if (body.compare(0, delimiter.size() - 2, delimiter, 2, std::string::npos) != 0) {
    pos = body.find(delimiter);
    if (pos == std::string::npos) malformed("no boundary line");
    pos += 2;
  }
  MultipartForm form;
  for (;;) {
    size_t p = pos + delimiter.size() - 2;           // just past "--boundary"
    if (body.compare(p, 2, "--") == 0) return form;  // the close delimiter; the epilogue is ignored
    p = std::min(body.size(), body.find_first_not_of(" \t", p));  // transport padding
    if (body.compare(p, 2, "\r\n") != 0) malformed("a boundary line does not end in CRLF");
    p += 2;

    if (body.compare(p, 2, "\r\n") == 0) malformed(kNoName);  // a part without headers
    const size_t headers_end = body.find("\r\n\r\n", p);
    if (headers_end == std::string::npos) malformed("the body ends inside a part's headers");
    FormPart part;
    parse_part_headers(body.substr(p, headers_end - p), part);
    const size_t content_start = headers_end + 4;
    const size_t next = body.find(delimiter, content_start);
    if (next == std::string::npos) {
      malformed("the body ends inside part '" + part.name + "' (no closing boundary)");
    }
    if (form.parts_.size() == kMaxParts)
      malformed("more than " + std::to_string(kMaxParts) + " parts");
    part.content = body.substr(content_start, next - content_start);
    form.parts_.push_back(std::move(part));
    pos = next + 2;
  }
}

const FormPart* MultipartForm::find(const std::string& name) const {
  for (const FormPart& part : parts_) {
    if (part.name == name) return &part;
  }
  return nullptr;
}

FormPart* MultipartForm::find(const std::string& name) {
  return const_cast<FormPart*>(std::as_const(*this).find(name));
}

}  // namespace p3d::server
