// The PNG heat map (Output/PNG file): the file decoded by an independent reader written here
// (bitwise CRC-32 and Adler-32, stored deflate blocks) must be a valid PNG whose pixels are the
// viridis colours of the field; bad input is refused by name.
#include "FracH2_HeatMap.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using frach2::app::fieldHeatMap;
using frach2::app::fieldPng;
using frach2::app::viridis;
using frach2::app::colourBarLabel;
using frach2::app::drawText;
using frach2::app::kColourBarLabelScale;
using frach2::app::RgbImage;
using frach2::app::textWidth;

std::uint32_t be32(const std::string& s, std::size_t at) {
  std::uint32_t v = 0;
  for (int k = 0; k < 4; ++k) v = (v << 8) | static_cast<unsigned char>(s[at + k]);
  return v;
}

// CRC-32 bit by bit (no table), as the PNG specification's sample code defines it.
std::uint32_t crcBitwise(const std::string& s) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (unsigned char ch : s) {
    c ^= ch;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return ~c;
}

struct Decoded {
  std::uint32_t width = 0, height = 0;
  std::string comment;
  std::vector<unsigned char> rgb;
};

// Reads a PNG of 8-bit RGB scanlines with filter 0 in a zlib stream of stored blocks.
Decoded decode(const std::string& png) {
  Decoded d;
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  std::size_t at = 8;
  std::string idat;
  bool sawEnd = false;
  while (at + 12 <= png.size()) {
    const std::uint32_t len = be32(png, at);
    const std::string type = png.substr(at + 4, 4);
    const std::string data = png.substr(at + 8, len);
    EXPECT_EQ(be32(png, at + 8 + len), crcBitwise(type + data)) << "CRC of chunk " << type;
    if (type == "IHDR") {
      d.width = be32(data, 0), d.height = be32(data, 4);
      EXPECT_EQ(data.substr(8, 5), std::string("\x08\x02\x00\x00\x00", 5));
    } else if (type == "tEXt") {
      d.comment = data.substr(data.find('\0') + 1);
    } else if (type == "IDAT") {
      idat += data;
    } else if (type == "IEND") {
      sawEnd = true;
    }
    at += 12 + len;
  }
  EXPECT_TRUE(sawEnd);
  EXPECT_EQ(at, png.size());
  // zlib: header, stored blocks, Adler-32
  EXPECT_EQ((static_cast<unsigned char>(idat[0]) * 256 + static_cast<unsigned char>(idat[1])) % 31, 0);
  std::string raw;
  std::size_t p = 2;
  for (;;) {
    const unsigned char hdr = idat[p];
    EXPECT_EQ(hdr & 6, 0) << "not a stored block";
    const unsigned len = static_cast<unsigned char>(idat[p + 1]) | (static_cast<unsigned char>(idat[p + 2]) << 8);
    const unsigned nlen = static_cast<unsigned char>(idat[p + 3]) | (static_cast<unsigned char>(idat[p + 4]) << 8);
    EXPECT_EQ(len ^ 0xFFFFu, nlen);
    raw += idat.substr(p + 5, len);
    p += 5 + len;
    if (hdr & 1) break;
  }
  std::uint32_t a = 1, b = 0;
  for (unsigned char c : raw) a = (a + c) % 65521, b = (b + a) % 65521;
  EXPECT_EQ(be32(idat, p), (b << 16) | a);
  EXPECT_EQ(raw.size(), static_cast<std::size_t>(d.height) * (3 * d.width + 1));
  for (std::uint32_t y = 0; y < d.height; ++y) {
    EXPECT_EQ(raw[y * (3 * d.width + 1)], '\0');
    for (std::uint32_t i = 0; i < 3 * d.width; ++i) d.rgb.push_back(raw[y * (3 * d.width + 1) + 1 + i]);
  }
  return d;
}

std::vector<unsigned char> pixel(const Decoded& d, std::uint32_t x, std::uint32_t y) {
  const std::size_t k = 3 * (static_cast<std::size_t>(y) * d.width + x);
  return {d.rgb[k], d.rgb[k + 1], d.rgb[k + 2]};
}

std::vector<unsigned char> colour(double t) {
  const auto c = viridis(t);
  return {c[0], c[1], c[2]};
}

}  // namespace

TEST(HeatMap, ViridisEndsAndMiddle) {
  EXPECT_EQ(colour(0), (std::vector<unsigned char>{68, 1, 84}));
  EXPECT_EQ(colour(1), (std::vector<unsigned char>{253, 231, 37}));
  EXPECT_EQ(colour(0.5), (std::vector<unsigned char>{33, 144, 141}));
  EXPECT_EQ(colour(-3), colour(0));
  EXPECT_EQ(colour(std::nan("")), colour(0));
}

TEST(HeatMap, GridFieldDecodesToItsColours) {
  // 30 x 12 grid on [0, 2.9] x [0, 1.1], h = 0.1, u = x: the columns run from min to max.
  const int nx = 30, ny = 12;
  std::vector<double> coords, u;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      coords.push_back(0.1 * i), coords.push_back(0.1 * j);
      u.push_back(0.1 * i);
    }
  std::string note;
  const Decoded d = decode(fieldPng(2, coords, u, 0.1, "u", &note));
  const int mag = 512 / nx;  // 17
  ASSERT_EQ(d.height, static_cast<std::uint32_t>(ny * mag));
  ASSERT_GT(d.width, static_cast<std::uint32_t>(nx * mag));
  EXPECT_NE(note.find("from 0 (dark blue) to 2.9 (yellow)"), std::string::npos) << note;
  EXPECT_NE(d.comment.find(note), std::string::npos);
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      ASSERT_EQ(pixel(d, i * mag + mag / 2, j * mag + mag / 2), colour(i / (nx - 1.0))) << i << " " << j;
  // the colour bar: maximum at the top, minimum at the bottom
  std::uint32_t barX = nx * mag;  // the colour bar: the first pixels right of the field that are not white
  while (barX < d.width && pixel(d, barX, d.height / 2) == std::vector<unsigned char>{255, 255, 255}) ++barX;
  ASSERT_LT(barX, d.width);
  EXPECT_EQ(pixel(d, barX, 0), colour(1));
  EXPECT_EQ(pixel(d, barX, d.height - 1), colour(0));
}

// Whether `text`, drawn by drawText, appears in img right of column x0 (its black pixels black, the
// glyph cells' other pixels white).
bool showsText(const RgbImage& img, int x0, const std::string& text) {
  const int s = kColourBarLabelScale, w = textWidth(text, s) - s, h = 5 * s;
  RgbImage t;
  t.width = w, t.height = h;
  t.rgb.assign(3 * w * h, 255);
  drawText(t, 0, 0, text, s);
  for (int y = 0; y + h <= img.height; ++y)
    for (int x = x0; x + w <= img.width; ++x) {
      bool same = true;
      for (int j = 0; j < h && same; ++j)
        for (int i = 0; i < w && same; ++i)
          same = img.rgb[3 * ((y + j) * img.width + x + i)] == t.rgb[3 * (j * w + i)] &&
                 img.rgb[3 * ((y + j) * img.width + x + i) + 1] == t.rgb[3 * (j * w + i) + 1];
      if (same) return true;
    }
  return false;
}

TEST(HeatMap, ColourBarCarriesValueLabels) {
  // u = x on [0, 2.9] x [0, 1.1]: labels 2.9 (top), 1.45 (middle), 0 (bottom) right of the bar.
  const int nx = 30, ny = 12;
  std::vector<double> coords, u;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) coords.push_back(0.1 * i), coords.push_back(0.1 * j), u.push_back(0.1 * i - 1e-3);
  const RgbImage img = fieldHeatMap(2, coords, u, 0.1, "u");
  const int right = nx * (512 / nx);
  EXPECT_EQ(colourBarLabel(2.899), "2.9");
  EXPECT_EQ(colourBarLabel(-1e-3), "-0.001");
  for (const std::string label : {"2.9", "1.45", "-0.001"}) EXPECT_TRUE(showsText(img, right, label)) << label;
  EXPECT_FALSE(showsText(img, right, "3.7"));  // (a value the field does not have)
  // Exponents, signs: every character the format gives has a glyph.
  RgbImage scratch;
  scratch.width = 200, scratch.height = 20;
  scratch.rgb.assign(3 * 200 * 20, 255);
  EXPECT_NO_THROW(drawText(scratch, 0, 0, colourBarLabel(-1.234e-17), 2));
  EXPECT_NO_THROW(drawText(scratch, 0, 0, colourBarLabel(6.02e+23), 2));
  EXPECT_THROW(drawText(scratch, 0, 0, "nan", 2), std::invalid_argument);
}

TEST(HeatMap, RowsRunFromTopToBottomAndHolesAreFilled) {
  // u = y on a grid with every other point of row 3 missing: y = max is the top row, the holes
  // take their neighbours' mean (the same y), non-finite values show magenta.
  std::vector<double> coords, u;
  for (int j = 0; j < 10; ++j)
    for (int i = 0; i < 10; ++i) {
      if (j == 3 && i % 2 == 1) continue;
      coords.push_back(i), coords.push_back(j);
      u.push_back(i == 9 && j == 9 ? std::nan("") : static_cast<double>(j));
    }
  std::string note;
  const auto img = fieldHeatMap(2, coords, u, 1.0, "u", &note);
  auto at = [&](int x, int y) {
    const std::size_t k = 3 * (static_cast<std::size_t>(y) * img.width + x);
    return std::vector<unsigned char>{img.rgb[k], img.rgb[k + 1], img.rgb[k + 2]};
  };
  const int mag = 51;
  EXPECT_EQ(at(0, 0), colour(1));                             // (0, 9): top left
  EXPECT_EQ(at(0, 9 * mag), colour(0));                       // (0, 0): bottom left
  EXPECT_EQ(at(1 * mag, (9 - 3) * mag), colour(3.0 / 9.0));   // a hole in row 3
  EXPECT_EQ(at(9 * mag, 0), (std::vector<unsigned char>{255, 0, 255}));  // the NaN
  EXPECT_NE(note.find("1 non-finite"), std::string::npos) << note;
}

TEST(HeatMap, ThreeDimensionsShowThePlaneNearestZero) {
  std::vector<double> coords, u;
  for (int k = -2; k <= 2; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 4; ++i) {
        coords.push_back(i), coords.push_back(j), coords.push_back(k);
        u.push_back(k == 0 ? i : 100.0 * k);  // only the plane z = 0 has values in [0, 3]
      }
  std::string note;
  const auto img = fieldHeatMap(3, coords, u, 1.0, "u", &note);
  EXPECT_NE(note.find("from 0 (dark blue) to 3 (yellow)"), std::string::npos) << note;
  EXPECT_NE(note.find("the plane z = 0"), std::string::npos) << note;
  EXPECT_EQ(img.height, 4 * 128);
}

TEST(HeatMap, BadInputIsRefusedByName) {
  const std::vector<double> c1{0, 1, 2}, u1{1, 2, 3};
  try {
    fieldPng(1, c1, u1, 1, "u");
    FAIL() << "1D accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("dimension 1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(fieldPng(2, {}, {}, 1, "u"), std::invalid_argument);
  EXPECT_THROW(fieldPng(2, {0, 0, 1}, {1, 2}, 1, "u"), std::invalid_argument);
}
