#include "server/web_app.h"

#include <spdlog/spdlog.h>

#include "pipeline/core/image_io.h"
#include "pipeline/core/sha256.h"
#include "proto/job_resource.h"

namespace p3d::server {
namespace fs = std::filesystem;

// The one hash is the stylesheet @google/model-viewer 4.4.0 adds to the document for itself
// (the browser test, tests/browser, fails when an upgrade changes it, and Chromium's console
// names the new hash). 'wasm-unsafe-eval' lets the viewer compile the WebAssembly decoders it
// bundles; it allows no JavaScript eval.
const char* const kWebContentSecurityPolicy =
    "default-src 'self'; script-src 'self' 'wasm-unsafe-eval'; "
    "style-src 'self' 'sha256-PXtZZkJMMyc18o/DN1ZEFOJ2qEGq95IQbVaJFMOXOb0='; "
    "img-src 'self' blob: data:; media-src 'self' blob:; "
    "connect-src 'self' blob: data:; worker-src 'self' blob:; object-src 'none'; "
    "base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

namespace {

bool ends_with(const std::string& text, const std::string& suffix) {
  return text.size() >= suffix.size() &&
         text.compare(text.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// Files under /vendor/ carry their pinned version in their name (web/CMakeLists.txt), so a
// browser may keep them; the app's own files are revalidated (304 by ETag) on every load so a
// new build shows at once.
std::string cache_control_for(const std::string& path) {
  return path.rfind("/vendor/", 0) == 0 ? "public, max-age=31536000, immutable" : "no-cache";
}

}  // namespace

std::string web_media_type(const std::string& name) {
  static const std::pair<const char*, const char*> kTypes[] = {
      {".html", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".json", "application/json"},
      {".svg", "image/svg+xml"},
      {".png", "image/png"},
      {".ico", "image/x-icon"},
      {".woff2", "font/woff2"},
      {".txt", "text/plain; charset=utf-8"},
  };
  for (const auto& [extension, type] : kTypes) {
    if (ends_with(name, extension)) return type;
  }
  return "application/octet-stream";
}

bool is_web_path(const std::string& path) {
  return path != "/metrics" && path != "/v1" && path.rfind("/v1/", 0) != 0;
}

WebApp::WebApp(const fs::path& dir) {
  std::error_code error;
  if (!fs::is_directory(dir, error)) {
    spdlog::warn("no web app in {} (the build installs it there); / answers 404", dir.string());
    return;
  }
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (!entry.is_regular_file()) continue;
    const std::string path = "/" + fs::relative(entry.path(), dir).generic_string();
    WebFile file;
    file.body = core::read_file_bytes(entry.path(), "web app file");
    file.media_type = web_media_type(path);
    file.etag = sha256_etag(core::sha256_hex(file.body));
    file.cache_control = cache_control_for(path);
    files_.emplace(path, std::move(file));
  }
  spdlog::info("web app: {} files from {}", files_.size(), dir.string());
}

const WebFile* WebApp::find(const std::string& path) const {
  const auto it = files_.find(path == "/" ? "/index.html" : path);
  return it == files_.end() ? nullptr : &it->second;
}

}  // namespace p3d::server
