#pragma once
// SHA-256 of files and byte strings (OpenSSL's libcrypto), for asset verification and ETags.

#include <filesystem>
#include <string>
#include <string_view>

namespace p3d::core {

std::string sha256_hex(std::string_view bytes);
// Throws std::runtime_error if the file cannot be read.
std::string sha256_file_hex(const std::filesystem::path& path);

}  // namespace p3d::core
