// Hashes that identify content: FNV-1a 64 for cache keys, split hashes and other stable
// fingerprints (the same on every platform and run, unlike std::hash), and SHA-256 of files
// (bundle weights, FGD encoders).
// Thread safety: an Fnv1a is one owner's state; the functions are reentrant.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace behave::core {

class Fnv1a {
 public:
  void add(const void* data, std::size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) {
      h_ ^= p[i];
      h_ *= 1099511628211ull;
    }
  }
  void add(std::string_view s) { add(s.data(), s.size()); }
  void add_u64(std::uint64_t v) {  // little-endian, whatever the host
    unsigned char b[8];
    for (int i = 0; i < 8; ++i) b[i] = static_cast<unsigned char>(v >> (8 * i));
    add(b, 8);
  }
  std::uint64_t value() const { return h_; }

 private:
  std::uint64_t h_ = 14695981039346656037ull;
};

// 16 lower-case hex digits.
std::string hex64(std::uint64_t v);

// Lower-case hex SHA-256 of a file's bytes. Throws std::runtime_error naming the file if it
// cannot be read.
std::string sha256_file(const std::string& path);

}  // namespace behave::core
