// FracH2_Png.hpp -- a minimal PNG encoder: 8-bit RGB, stored (uncompressed) deflate blocks, its
// own CRC-32 and Adler-32, so that the engine writes images (writeBlockStructurePNG) without
// a zlib or image library dependency.
#ifndef FRACH2_PNG_HPP
#define FRACH2_PNG_HPP

#include <string>
#include <vector>

namespace frach2 {

/// The PNG file of an image (8-bit RGB, uncompressed deflate blocks, own CRC-32/Adler-32): rgb
/// holds width*height*3 bytes, row-major from the top (std::invalid_argument otherwise); a
/// non-empty `comment` goes into a tEXt chunk ("Comment").
std::string encodePNG(int width, int height, const std::vector<unsigned char>& rgb, const std::string& comment = "");
/// encodePNG written to `filename` (std::runtime_error naming it when it cannot be written).
void writePNG(const std::string& filename, int width, int height, const std::vector<unsigned char>& rgb,
              const std::string& comment = "");

}  // namespace frach2

#endif
