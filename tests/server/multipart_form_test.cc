// The upload routes' multipart/form-data parser (server/multipart_form.h).

#include "server/multipart_form.h"

#include <gtest/gtest.h>

#include "proto/error.h"

namespace p3d::server {
namespace {

const std::string kType = "multipart/form-data; boundary=XyZ";

std::string part(const std::string& headers, const std::string& content) {
  return "--XyZ\r\n" + headers + "\r\n\r\n" + content + "\r\n";
}

// The detail of the Error(kBadRequest) that parsing `body` throws, "" when it parses.
std::string refusal(const std::string& body, const std::string& type = kType) {
  try {
    MultipartForm::parse(type, body);
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kBadRequest) << e.what();
    return e.what();
  }
  return "";
}

TEST(MultipartFormTest, BoundaryIsTakenFromTheMediaTypeQuotedOrNot) {
  EXPECT_EQ(MultipartForm::boundary_of("multipart/form-data; boundary=abc"), "abc");
  EXPECT_EQ(MultipartForm::boundary_of("Multipart/Form-Data;charset=utf-8; BOUNDARY=\"a;b c\""),
            "a;b c");
  EXPECT_EQ(MultipartForm::boundary_of("multipart/form-data"), "");
  EXPECT_EQ(MultipartForm::boundary_of("multipart/form-data; boundary="), "");
  EXPECT_EQ(MultipartForm::boundary_of("multipart/mixed; boundary=abc"), "");
  EXPECT_EQ(MultipartForm::boundary_of("multipart/form-data; boundary=" + std::string(201, 'a')),
            "");
  EXPECT_TRUE(MultipartForm::is_form_data("MULTIPART/form-data ; boundary=x"));
  EXPECT_FALSE(MultipartForm::is_form_data("application/json"));
}

// Content is kept byte for byte: CR, LF, NUL, "--" and the boundary itself where it does not
// follow a CRLF; a preamble and an epilogue are ignored.
TEST(MultipartFormTest, PartsKeepTheirBytesNameFilenameAndType) {
  const std::string binary = std::string("\r\n-\0\r", 5) + "\r\n--X\n--XyZ a--XyZ";
  const std::string body =
      "a preamble\r\n" +
      part(
          "Content-Disposition: form-data; name=\"content\"; filename=\"a \\\"b\\\".png\"\r\n"
          "content-type:  image/png ",
          binary) +
      part("CONTENT-DISPOSITION: form-data; name=params", "{}") +
      part("Content-Disposition: form-data; name=\"empty\"", "") + "--XyZ--\r\nan epilogue";
  const MultipartForm form = MultipartForm::parse(kType, body);
  ASSERT_EQ(form.parts().size(), 3u);
  const FormPart* content = form.find("content");
  ASSERT_NE(content, nullptr);
  EXPECT_EQ(content->content, binary);
  EXPECT_EQ(content->filename, "a \"b\".png");
  EXPECT_EQ(content->content_type, "image/png");
  EXPECT_EQ(form.find("params")->content, "{}");
  EXPECT_EQ(form.find("params")->filename, "");
  EXPECT_EQ(form.find("params")->content_type, "");
  EXPECT_TRUE(form.has("empty"));
  EXPECT_EQ(form.find("empty")->content, "");
  EXPECT_FALSE(form.has("style"));
  EXPECT_EQ(MultipartForm::parse(kType, "--XyZ--").parts().size(), 0u);
  // A name given twice is kept twice (the routes refuse it naming the part); find gives the first.
  const MultipartForm twice = MultipartForm::parse(
      kType, part("Content-Disposition: form-data; name=a", "1") +
                 part("Content-Disposition: form-data; name=a", "2") + "--XyZ--");
  ASSERT_EQ(twice.parts().size(), 2u);
  EXPECT_EQ(twice.find("a")->content, "1");
}

TEST(MultipartFormTest, EachMalformedBodyIsRefusedSayingWhy) {
  const std::string ok = part("Content-Disposition: form-data; name=\"a\"", "1");
  EXPECT_EQ(refusal(ok + "--XyZ--"), "");
  EXPECT_NE(refusal(ok + "--XyZ--", "multipart/form-data").find("boundary"), std::string::npos);
  EXPECT_NE(refusal("no delimiter at all").find("no boundary line"), std::string::npos);
  EXPECT_NE(refusal(ok).find("ends inside part 'a'"), std::string::npos);
  EXPECT_NE(refusal("--XyZ\r\nContent-Disposition: form-data; name=\"a\"\r\n").find("headers"),
            std::string::npos);
  EXPECT_NE(refusal("--XyZ junk\r\n").find("CRLF"), std::string::npos);
  EXPECT_NE(refusal(part("Content-Disposition: attachment; name=\"a\"", "1") + "--XyZ--")
                .find("form-data with a name"),
            std::string::npos);
  EXPECT_NE(refusal(part("Content-Type: text/plain", "1") + "--XyZ--").find("name"),
            std::string::npos);
  EXPECT_NE(refusal(part("no colon here", "1") + "--XyZ--").find("':'"), std::string::npos);
  EXPECT_NE(refusal("--XyZ\r\n\r\n1\r\n--XyZ--").find("name"), std::string::npos);
  std::string many;
  for (int i = 0; i < 65; ++i) {
    many += part("Content-Disposition: form-data; name=\"p" + std::to_string(i) + "\"", "");
  }
  EXPECT_NE(refusal(many + "--XyZ--").find("more than 64 parts"), std::string::npos);
}

}  // namespace
}  // namespace p3d::server
