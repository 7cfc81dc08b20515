// FracH2_Png.cpp -- the minimal PNG encoder (FracH2_Png.hpp).
#include "FracH2_Png.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

namespace frach2 {

// ---------------------------------------------------------------------------------
// PNG: signature, IHDR, one IDAT holding a zlib stream of stored (uncompressed)
// deflate blocks, IEND.  CRC-32 (PNG chunks) and Adler-32 (zlib trailer) computed here.
// ---------------------------------------------------------------------------------
namespace {

struct Crc32Table {
  std::uint32_t v[256];
  Crc32Table() {
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      v[i] = c;
    }
  }
};

std::uint32_t crc32(const unsigned char* p, std::size_t n, std::uint32_t crc = 0) {
  // A function-local static object: C++11 initialises it exactly once, thread-safely (the
  // old lazily filled array with a bool flag raced when two threads wrote PNGs at once).
  static const Crc32Table tableObject;
  const std::uint32_t* table = tableObject.v;
  crc = ~crc;
  for (std::size_t i = 0; i < n; ++i) crc = table[(crc ^ p[i]) & 0xFFu] ^ (crc >> 8);
  return ~crc;
}

void put32(std::vector<unsigned char>& v, std::uint32_t x) {
  v.push_back(static_cast<unsigned char>(x >> 24));
  v.push_back(static_cast<unsigned char>(x >> 16));
  v.push_back(static_cast<unsigned char>(x >> 8));
  v.push_back(static_cast<unsigned char>(x));
}

void chunk(std::vector<unsigned char>& out, const char* type,
           const std::vector<unsigned char>& data) {
  put32(out, static_cast<std::uint32_t>(data.size()));
  std::vector<unsigned char> td(type, type + 4);
  td.insert(td.end(), data.begin(), data.end());
  out.insert(out.end(), td.begin(), td.end());
  put32(out, crc32(td.data(), td.size()));
}

}  // namespace

std::string encodePNG(int width, int height, const std::vector<unsigned char>& rgb, const std::string& comment) {
  if (width <= 0 || height <= 0 ||
      rgb.size() != static_cast<std::size_t>(width) * height * 3)
    throw std::invalid_argument("frach2::encodePNG: rgb must hold width*height*3 bytes (the image is " +
                                std::to_string(width) + " x " + std::to_string(height) + ", rgb " +
                                std::to_string(rgb.size()) + " bytes)");
  // Raw scanlines with filter byte 0.
  std::vector<unsigned char> raw;
  raw.reserve(static_cast<std::size_t>(height) * (3 * width + 1));
  for (int y = 0; y < height; ++y) {
    raw.push_back(0);
    raw.insert(raw.end(), rgb.begin() + static_cast<std::size_t>(y) * width * 3,
               rgb.begin() + static_cast<std::size_t>(y + 1) * width * 3);
  }
  std::vector<unsigned char> z;
  z.push_back(0x78);
  z.push_back(0x01);
  std::size_t pos = 0;
  do {
    const std::size_t len = std::min<std::size_t>(65535, raw.size() - pos);
    const bool last = pos + len == raw.size();
    z.push_back(last ? 1 : 0);
    z.push_back(static_cast<unsigned char>(len & 0xFF));
    z.push_back(static_cast<unsigned char>(len >> 8));
    z.push_back(static_cast<unsigned char>(~len & 0xFF));
    z.push_back(static_cast<unsigned char>((~len >> 8) & 0xFF));
    z.insert(z.end(), raw.begin() + pos, raw.begin() + pos + len);
    pos += len;
  } while (pos < raw.size());
  std::uint32_t a = 1, b = 0;
  for (unsigned char c : raw) {
    a = (a + c) % 65521u;
    b = (b + a) % 65521u;
  }
  put32(z, (b << 16) | a);

  std::vector<unsigned char> out = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  std::vector<unsigned char> ihdr;
  put32(ihdr, static_cast<std::uint32_t>(width));
  put32(ihdr, static_cast<std::uint32_t>(height));
  ihdr.insert(ihdr.end(), {8, 2, 0, 0, 0});  // 8-bit, RGB, deflate, filter 0, no interlace
  chunk(out, "IHDR", ihdr);
  if (!comment.empty()) {
    std::vector<unsigned char> text = {'C', 'o', 'm', 'm', 'e', 'n', 't', 0};
    text.insert(text.end(), comment.begin(), comment.end());
    chunk(out, "tEXt", text);
  }
  chunk(out, "IDAT", z);
  chunk(out, "IEND", {});
  return std::string(out.begin(), out.end());
}

void writePNG(const std::string& filename, int width, int height, const std::vector<unsigned char>& rgb,
              const std::string& comment) {
  const std::string out = encodePNG(width, height, rgb, comment);
  std::FILE* f = std::fopen(filename.c_str(), "wb");
  if (!f) throw std::runtime_error("frach2::writePNG: cannot open '" + filename + "' for writing");
  const std::size_t w = std::fwrite(out.data(), 1, out.size(), f);
  const int rc = std::fclose(f);
  if (w != out.size() || rc != 0)
    throw std::runtime_error("frach2::writePNG: error writing '" + filename + "'");
}

}  // namespace frach2
