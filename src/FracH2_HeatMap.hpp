// The solution field as a PNG heat map (Output/PNG file): one pixel per particle spacing,
// the viridis colour map from the field's minimum (dark blue) to its maximum (yellow), a colour
// bar on the right labelled with the maximum, middle and minimum values, the value range in the PNG's text chunk and in the returned note.
// Self-contained (no libpng/zlib): the image data go into stored deflate blocks, so the file is
// about 3 bytes per pixel; a 1,281 x 1,281 grid is a 4.9 MB file.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace frach2 {
namespace app {

/// The viridis colour of t in [0, 1] (clamped), as 8-bit RGB.
std::array<std::uint8_t, 3> viridis(double t);

/// An 8-bit RGB image, row-major from the top row.
struct RgbImage {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  ///< 3 * width * height bytes
};

/// The colour bar's labels: the maximum at its top, the middle value, the minimum at its bottom,
/// each colourBarLabel(v) ("%.3g") drawn in black at kColourBarLabelScale x a 3 x 5 pixel font.
constexpr int kColourBarLabelScale = 3;
std::string colourBarLabel(double v);
/// Width in pixels of `text` drawn by drawText at `scale` (4 x scale per character).
int textWidth(const std::string& text, int scale);
/// Draws `text` (digits, '.', '-', '+', 'e'; anything else: std::invalid_argument) in black, its
/// top-left corner at (x0, y0), clipped to the image.
void drawText(RgbImage& img, int x0, int y0, const std::string& text, int scale);

/// Encodes `img` as a PNG file (8-bit RGB, no interlace); `comment` goes into a tEXt chunk.
std::string encodePng(const RgbImage& img, const std::string& comment);

/// The heat map of a 2D field (dim = 2), or of the plane of particles nearest z = 0 (dim = 3):
/// coords point-major (N x dim), one value per point, h the particle spacing (<= 0: estimated
/// from the extent and N).  Each pixel shows the mean of the particles that fall in it; pixels
/// without a particle take the mean of their filled neighbours (two passes), the rest stay light
/// grey; non-finite values are magenta.  The image is magnified by an integer factor to at least
/// 512 pixels on its longer side and has at most 2,048 pixels of field per side.  `note` gets a
/// one-line description (size, value range, colours).  Throws std::invalid_argument for dim 1
/// (a heat map needs a plane) or no points.
RgbImage fieldHeatMap(int dim, const std::vector<double>& coords, const std::vector<double>& values, double h,
                      const std::string& fieldName, std::string* note = nullptr);

/// fieldHeatMap encoded as PNG, its note in the PNG's comment.
std::string fieldPng(int dim, const std::vector<double>& coords, const std::vector<double>& values, double h,
                     const std::string& fieldName, std::string* note = nullptr);

}  // namespace app
}  // namespace frach2
