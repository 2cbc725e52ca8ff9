#pragma once
// A multipart/form-data body (RFC 7578, RFC 2046 section 5.1) parsed whole.
//
// The upload routes read their body in one piece and parse it here instead of using httplib's
// streaming parser: Debian's cpp-httplib 0.11.4 loses the form when the first piece of the body
// read from the socket ends before the first boundary line, so a client that writes its body in
// pieces (Node.js 18's fetch does) got 400 for a well-formed upload.

#include <string>
#include <vector>

namespace p3d::server {

struct FormPart {
  std::string name;          // Content-Disposition's name
  std::string filename;      // its filename, "" when it has none
  std::string content_type;  // the part's Content-Type, "" when it has none
  std::string content;
};

class MultipartForm {
 public:
  // Whether a Content-Type's media type is multipart/form-data (case-insensitive).
  static bool is_form_data(const std::string& content_type);
  // The boundary of a `multipart/form-data; boundary=...` Content-Type, "" when the media type
  // is another or it has no valid boundary.
  static std::string boundary_of(const std::string& content_type);

  // Throws Error(kBadRequest) saying what is malformed: no boundary, no delimiter line, a part
  // without a form-data name, more than 64 parts, or a body that ends inside a part.
  static MultipartForm parse(const std::string& content_type, const std::string& body);

  const std::vector<FormPart>& parts() const { return parts_; }
  // The first part called `name`, nullptr when there is none. The mutable one lets a caller
  // move a large part's content out instead of copying it.
  const FormPart* find(const std::string& name) const;
  FormPart* find(const std::string& name);
  bool has(const std::string& name) const { return find(name) != nullptr; }

 private:
  std::vector<FormPart> parts_;
};

}  // namespace p3d::server
