// The PNG heat map of a particle field (FracH2_HeatMap.hpp).
#include "FracH2_HeatMap.hpp"

#include "FracH2_Png.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace frach2 {
namespace app {

std::array<std::uint8_t, 3> viridis(double t) {
  // matplotlib's viridis at nine equally spaced stops; linear in between.
  static const double stops[9][3] = {{68, 1, 84},    {71, 44, 122},  {59, 81, 139},
                                     {44, 113, 142}, {33, 144, 141}, {39, 173, 129},
                                     {92, 200, 99},  {170, 220, 50}, {253, 231, 37}};
  if (!(t >= 0)) t = 0;  // NaN too
  if (t > 1) t = 1;
  const double s = t * 8;
  const int k = std::min(7, static_cast<int>(s));
  const double f = s - k;
  std::array<std::uint8_t, 3> c;
  for (int j = 0; j < 3; ++j)
    c[j] = static_cast<std::uint8_t>(std::lround(stops[k][j] + f * (stops[k + 1][j] - stops[k][j])));
  return c;
}

std::string encodePng(const RgbImage& img, const std::string& comment) {
  return encodePNG(img.width, img.height, img.rgb, comment);  // (the engine's encoder, FracH2_Png.hpp)
}

namespace {
// A 3 x 5 pixel font for the colour bar's numbers: each glyph five rows of three bits (MSB left).
struct Glyph { char c; std::uint8_t rows[5]; };
constexpr Glyph kGlyphs[] = {
    {'0', {7, 5, 5, 5, 7}}, {'1', {2, 6, 2, 2, 7}}, {'2', {7, 1, 7, 4, 7}}, {'3', {7, 1, 7, 1, 7}},
    {'4', {5, 5, 7, 1, 1}}, {'5', {7, 4, 7, 1, 7}}, {'6', {7, 4, 7, 5, 7}}, {'7', {7, 1, 1, 1, 1}},
    {'8', {7, 5, 7, 5, 7}}, {'9', {7, 5, 7, 1, 7}}, {'.', {0, 0, 0, 0, 2}}, {'-', {0, 0, 7, 0, 0}},
    {'+', {0, 2, 7, 2, 0}}, {'e', {0, 3, 7, 4, 3}}};
}  // namespace

std::string colourBarLabel(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

int textWidth(const std::string& text, int scale) { return static_cast<int>(text.size()) * 4 * scale; }

void drawText(RgbImage& img, int x0, int y0, const std::string& text, int scale) {
  for (std::size_t k = 0; k < text.size(); ++k) {
    const Glyph* g = nullptr;
    for (const auto& cand : kGlyphs)
      if (cand.c == text[k]) g = &cand;
    if (!g) throw std::invalid_argument(std::string("drawText: no glyph for '") + text[k] + "'");
    for (int r = 0; r < 5; ++r)
      for (int c = 0; c < 3; ++c) {
        if (!((g->rows[r] >> (2 - c)) & 1)) continue;
        for (int j = 0; j < scale; ++j)
          for (int i = 0; i < scale; ++i) {
            const int x = x0 + static_cast<int>(k) * 4 * scale + c * scale + i, y = y0 + r * scale + j;
            if (x < 0 || y < 0 || x >= img.width || y >= img.height) continue;
            std::uint8_t* p = &img.rgb[3 * (static_cast<std::size_t>(y) * img.width + x)];
            p[0] = p[1] = p[2] = 0;
          }
      }
  }
}

RgbImage fieldHeatMap(int dim, const std::vector<double>& coords, const std::vector<double>& values, double h,
                      const std::string& fieldName, std::string* note) {
  if (dim != 2 && dim != 3)
    throw std::invalid_argument("PNG heat map: needs a 2D or 3D particle set (got dimension " +
                                std::to_string(dim) + ")");
  const std::size_t n = values.size();
  if (n == 0 || coords.size() != n * dim)
    throw std::invalid_argument("PNG heat map: no particles, or coordinates and values of different lengths");

  // The points of the picture: all of them in 2D, the plane nearest z = 0 in 3D.
  std::vector<std::size_t> pts;
  double zPlane = 0;
  if (dim == 3) {
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < n; ++i)
      if (std::abs(coords[3 * i + 2]) < best) best = std::abs(coords[3 * i + 2]), zPlane = coords[3 * i + 2];
  }
  double xmin = std::numeric_limits<double>::infinity(), xmax = -xmin, ymin = xmin, ymax = -xmin;
  for (std::size_t i = 0; i < n; ++i) {
    if (dim == 3 && std::abs(coords[3 * i + 2] - zPlane) > 0.5 * (h > 0 ? h : 0)) continue;
    pts.push_back(i);
    xmin = std::min(xmin, coords[dim * i]), xmax = std::max(xmax, coords[dim * i]);
    ymin = std::min(ymin, coords[dim * i + 1]), ymax = std::max(ymax, coords[dim * i + 1]);
  }
  const double ex = xmax - xmin, ey = ymax - ymin;
  if (!(h > 0)) h = std::max(ex, ey) / std::max(1.0, std::sqrt(static_cast<double>(pts.size())) - 1);
  if (!(h > 0)) h = 1;
  // One pixel per spacing, at most 2,048 per side.
  const double cap = 2048;
  double cells = std::max(ex, ey) / h + 1;
  const double scale = cells > cap ? cap / cells : 1.0;
  const int W = std::max(1, static_cast<int>(std::lround(ex / h * scale)) + 1);
  const int H = std::max(1, static_cast<int>(std::lround(ey / h * scale)) + 1);

  double vmin = std::numeric_limits<double>::infinity(), vmax = -vmin;
  std::size_t nonFinite = 0;
  for (std::size_t i : pts) {
    if (!std::isfinite(values[i])) {
      ++nonFinite;
      continue;
    }
    vmin = std::min(vmin, values[i]), vmax = std::max(vmax, values[i]);
  }
  std::vector<double> sum(static_cast<std::size_t>(W) * H, 0.0);
  std::vector<int> count(sum.size(), 0);  // -1: a non-finite value fell here
  for (std::size_t i : pts) {
    const int px = ex > 0 ? static_cast<int>(std::lround((coords[dim * i] - xmin) / ex * (W - 1))) : 0;
    const int py = ey > 0 ? static_cast<int>(std::lround((ymax - coords[dim * i + 1]) / ey * (H - 1))) : 0;
    const std::size_t k = static_cast<std::size_t>(py) * W + px;
    if (!std::isfinite(values[i])) count[k] = -1;
    if (count[k] < 0) continue;
    sum[k] += values[i];
    ++count[k];
  }
  // Fill holes (irregular clouds, pixels between particles) from filled neighbours, twice.
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<double> s2 = sum;
    std::vector<int> c2 = count;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const std::size_t k = static_cast<std::size_t>(y) * W + x;
        if (count[k] != 0) continue;
        double s = 0;
        int c = 0;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const int xx = x + dx, yy = y + dy;
            if (xx < 0 || yy < 0 || xx >= W || yy >= H) continue;
            const std::size_t kk = static_cast<std::size_t>(yy) * W + xx;
            if (count[kk] > 0) s += sum[kk] / count[kk], ++c;
          }
        if (c > 0) s2[k] = s / c, c2[k] = 1;
      }
    sum.swap(s2);
    count.swap(c2);
  }

  const double range = vmax - vmin;
  auto colourOf = [&](double v) { return viridis(range > 0 ? (v - vmin) / range : 0.5); };
  const int mag = std::max(1, 512 / std::max(W, H));
  const int gap = 8 * mag > 24 ? 24 : 8 * mag, bar = 3 * gap;
  // The bar's labels (maximum, middle, minimum) right of it, in black, kColourBarLabelScale x the font.
  auto label = [](double v) { return std::isfinite(v) ? colourBarLabel(v) : std::string(); };  // (none: no label)
  const std::string labels[3] = {label(vmax), label(0.5 * (vmin + vmax)), label(vmin)};
  int labelWidth = 0;
  for (const auto& l : labels) labelWidth = std::max(labelWidth, textWidth(l, kColourBarLabelScale));
  RgbImage img;
  img.width = W * mag + 2 * gap + bar + gap / 2 + labelWidth + gap / 2;
  img.height = H * mag;
  img.rgb.assign(3 * static_cast<std::size_t>(img.width) * img.height, 255);
  auto put = [&](int x, int y, const std::array<std::uint8_t, 3>& c) {
    std::uint8_t* p = &img.rgb[3 * (static_cast<std::size_t>(y) * img.width + x)];
    p[0] = c[0], p[1] = c[1], p[2] = c[2];
  };
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const std::size_t k = static_cast<std::size_t>(y) * W + x;
      const std::array<std::uint8_t, 3> c =
          count[k] < 0 ? std::array<std::uint8_t, 3>{255, 0, 255}
                       : count[k] == 0 ? std::array<std::uint8_t, 3>{235, 235, 235} : colourOf(sum[k] / count[k]);
      for (int j = 0; j < mag; ++j)
        for (int i = 0; i < mag; ++i) put(x * mag + i, y * mag + j, c);
    }
  // The colour bar: the maximum at the top, the minimum at the bottom.
  for (int y = 0; y < img.height; ++y) {
    const double t = img.height > 1 ? 1.0 - static_cast<double>(y) / (img.height - 1) : 0.5;
    for (int x = W * mag + gap; x < W * mag + gap + bar; ++x) put(x, y, viridis(t));
  }
  {
    const int lx = W * mag + gap + bar + gap / 2, th = 5 * kColourBarLabelScale;
    drawText(img, lx, 0, labels[0], kColourBarLabelScale);
    if (img.height >= 4 * th) drawText(img, lx, (img.height - th) / 2, labels[1], kColourBarLabelScale);
    if (img.height >= 2 * th) drawText(img, lx, img.height - th, labels[2], kColourBarLabelScale);
  }
  if (note) {
    char buf[512];
    std::snprintf(buf, sizeof buf,
                  "%d x %d pixels (%d x %d cells of %.4g, x %d), %s from %.6g (dark blue) to %.6g (yellow), "
                  "colour bar at the right, labelled%s%s",
                  img.width, img.height, W, H, h / scale, mag, fieldName.c_str(), vmin, vmax,
                  dim == 3 ? (", the plane z = " + std::to_string(zPlane)).c_str() : "",
                  nonFinite ? (", " + std::to_string(nonFinite) + " non-finite values in magenta").c_str() : "");
    *note = buf;
  }
  return img;
}

std::string fieldPng(int dim, const std::vector<double>& coords, const std::vector<double>& values, double h,
                     const std::string& fieldName, std::string* note) {
  std::string text;
  const RgbImage img = fieldHeatMap(dim, coords, values, h, fieldName, &text);
  if (note) *note = text;
  return encodePng(img, fieldName + ": " + text);
}

}  // namespace app
}  // namespace frach2
