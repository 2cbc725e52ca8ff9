#pragma once
// The browser app of web/ (the build installs it as <exe dir>/web), served by the service at /.
// Its files are read into memory once at start: a request path is only ever a key of that
// table, never part of a file path, and each answer carries its media type, a strong ETag, a
// caching policy and the Content-Security-Policy that keeps the page to its own origin.

#include <filesystem>
#include <map>
#include <string>

namespace p3d::server {

struct WebFile {
  std::string body;
  std::string media_type;
  std::string etag;  // quoted strong ETag of the body
  std::string cache_control;
};

// Every script, style, picture and connection of the page comes from the service itself
// (nothing from a CDN); blob: and data: are where the 3D viewer decodes the .glb's texture.
extern const char* const kWebContentSecurityPolicy;

class WebApp {
 public:
  // Reads every regular file below `dir`; a folder that is missing gives an empty app.
  explicit WebApp(const std::filesystem::path& dir);

  // The file for a request path ("/" is "/index.html"); nullptr when there is none.
  const WebFile* find(const std::string& path) const;
  bool empty() const { return files_.empty(); }

 private:
  std::map<std::string, WebFile> files_;  // by request path, e.g. "/app.js"
};

// By the name's extension; application/octet-stream for an unknown one.
std::string web_media_type(const std::string& name);

// The paths the web app answers: everything outside the API (/v1/...) and /metrics. They need
// no API key, since a browser sends none when it loads a page.
bool is_web_path(const std::string& path);

}  // namespace p3d::server
