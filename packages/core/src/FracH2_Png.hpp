// FracH2_Png.hpp -- a minimal PNG encoder: 8-bit RGB, stored (uncompressed) deflate blocks, its
// own CRC-32 and Adler-32, so that the engine writes images (writeBlockStructurePNG) without
// a zlib or image library dependency.
#ifndef FRACH2_PNG_HPP
#define FRACH2_PNG_HPP

#include <string>
#include <vector>

namespace frach2 {

/// Minimal PNG encoder (8-bit RGB, uncompressed deflate blocks, own CRC-32/Adler-32).
/// rgb: width*height*3 bytes, row-major from the top.
void writePNG(const std::string& filename, int width, int height,
              const std::vector<unsigned char>& rgb);

}  // namespace frach2

#endif
