// FracH2_ParticleSet.cpp -- grids, disk, CSV input/output and validation of particle sets.
#include "FracH2_ParticleSet.hpp"

#include "FracH2_FormatNumber.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <system_error>

namespace frach2 {
namespace {

const char* const kAxisNames[3] = {"x", "y", "z"};

void checkDim(const char* fn, int dim) {
  if (dim < 1 || dim > 3)
    throw std::invalid_argument(std::string(fn) + ": dim = " + std::to_string(dim) + " is not 1, 2 or 3");
}

/// Checks the box and the per-dimension counts of a grid; returns the number of points.
std::int64_t checkGrid(const char* fn, int dim, const std::array<double, 3>& lo,
                       const std::array<double, 3>& hi, const std::array<std::int64_t, 3>& n,
                       std::int64_t minCount) {
  checkDim(fn, dim);
  std::int64_t total = 1;
  for (int k = 0; k < dim; ++k) {
    const std::string axis = kAxisNames[k];
    if (!std::isfinite(lo[k]) || !std::isfinite(hi[k]) || !(hi[k] > lo[k]))
      throw std::invalid_argument(std::string(fn) + ": the " + axis + " range [" + formatNumber(lo[k]) + ", " +
                                  formatNumber(hi[k]) + "] must be finite with lo < hi");
    if (n[k] < minCount)
      throw std::invalid_argument(std::string(fn) + ": n[" + std::to_string(k) + "] = " + std::to_string(n[k]) +
                                  " must be >= " + std::to_string(minCount));
    // 2^62 points is far beyond memory; the check only keeps the product from overflowing.
    if (total > (std::int64_t(1) << 62) / n[k])
      throw std::invalid_argument(std::string(fn) + ": the grid has too many points");
    total *= n[k];
  }
  return total;
}

/// "81x81 on [-4,4]^2" or "81x41 on [-4,4]x[-2,2]".
std::string gridText(int dim, const std::array<double, 3>& lo, const std::array<double, 3>& hi,
                     const std::array<std::int64_t, 3>& n) {
  std::string counts, box;
  bool sameBox = true;
  for (int k = 0; k < dim; ++k) {
    counts += (k ? "x" : "") + std::to_string(n[k]);
    box += std::string(k ? "x" : "") + "[" + formatNumber(lo[k]) + "," + formatNumber(hi[k]) + "]";
    sameBox = sameBox && lo[k] == lo[0] && hi[k] == hi[0];
  }
  if (sameBox && dim > 1) box = "[" + formatNumber(lo[0]) + "," + formatNumber(hi[0]) + "]^" + std::to_string(dim);
  return counts + " on " + box;
}

/// Spacing of a (possibly anisotropic) grid: h if all h_k agree, else the geometric mean.
double gridSpacing(int dim, const double* h) {
  bool same = true;
  for (int k = 1; k < dim; ++k) same = same && std::fabs(h[k] - h[0]) <= 1e-14 * h[0];
  if (same) return h[0];
  double v = 1;
  for (int k = 0; k < dim; ++k) v *= h[k];
  return std::pow(v, 1.0 / dim);
}

/// n >= 2 nodes lo + (hi-lo) i/(n-1).  The lower half is measured from lo and the upper half
/// from hi, so both ends are exact and a symmetric box gives coordinates symmetric to the ulp
/// (x_i = -x_{n-1-i}, the middle node exactly 0), which keeps the grid's mirror symmetry exact.
std::vector<double> nodalAxis(double lo, double hi, std::int64_t n) {
  std::vector<double> a(static_cast<std::size_t>(n));
  const double len = hi - lo, m = static_cast<double>(n - 1);
  for (std::int64_t i = 0; i < n; ++i)
    a[i] = 2 * i < n ? lo + (len * static_cast<double>(i)) / m : hi - (len * static_cast<double>(n - 1 - i)) / m;
  return a;
}

/// n >= 1 cell centres lo + (hi-lo)(i + 1/2)/n, symmetric in the same way.
std::vector<double> cellAxis(double lo, double hi, std::int64_t n) {
  std::vector<double> a(static_cast<std::size_t>(n));
  const double len = hi - lo, m = static_cast<double>(2 * n);
  for (std::int64_t i = 0; i < n; ++i)
    a[i] = 2 * i + 1 < n ? lo + (len * static_cast<double>(2 * i + 1)) / m
                         : hi - (len * static_cast<double>(2 * (n - 1 - i) + 1)) / m;
  return a;
}

/// Fills a tensor grid whose coordinate i in dimension k is axis[k][i]; x fastest.
void fillTensor(ParticleSet& ps, const std::vector<double> axis[3], double volume) {
  const int dim = ps.dim;
  std::int64_t total = 1;
  for (int k = 0; k < dim; ++k) total *= static_cast<std::int64_t>(axis[k].size());
  ps.coords.resize(static_cast<std::size_t>(total * dim));
  ps.volumes.assign(static_cast<std::size_t>(total), volume);
  std::int64_t idx[3] = {0, 0, 0};
  for (std::int64_t p = 0; p < total; ++p) {
    for (int k = 0; k < dim; ++k) ps.coords[p * dim + k] = axis[k][idx[k]];
    for (int k = 0; k < dim; ++k) {  // odometer, x fastest
      if (++idx[k] < static_cast<std::int64_t>(axis[k].size())) break;
      idx[k] = 0;
    }
  }
}

std::string formatPoint(const double* x, int dim) {
  std::string s = "(";
  for (int k = 0; k < dim; ++k) s += (k ? ", " : "") + formatNumber(x[k]);
  return s + ")";
}

/// The first exact duplicate (in index order of the later point): indices i < j, or {-1, -1}.
std::pair<std::int64_t, std::int64_t> findDuplicate(const std::vector<double>& coords, int dim) {
  const std::int64_t n = static_cast<std::int64_t>(coords.size()) / dim;
  std::vector<std::int64_t> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), std::int64_t(0));
  const auto less = [&](std::int64_t a, std::int64_t b) {
    for (int k = 0; k < dim; ++k) {
      const double xa = coords[a * dim + k], xb = coords[b * dim + k];
      if (xa < xb) return true;
      if (xb < xa) return false;
    }
    return false;
  };
  // Stable: within a group of equal points the indices stay increasing.
  std::stable_sort(order.begin(), order.end(), less);
  // Runs of equal points: the first two members of a run are its two smallest indices.
  // Report the run whose second member comes first (the first duplicate in input order).
  std::pair<std::int64_t, std::int64_t> best{-1, -1};
  for (std::int64_t q = 0; q + 1 < n;) {
    std::int64_t e = q + 1;
    while (e < n && !less(order[q], order[e])) ++e;  // sorted: equal iff not less
    if (e - q >= 2 && (best.second < 0 || order[q + 1] < best.second)) best = {order[q], order[q + 1]};
    q = e;
  }
  return best;
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

enum class ParseStatus { Ok, NotANumber, OutOfRange };

/// Whole-field number parse (locale independent; "1.0abc" is not a number; "nan"/"inf" parse and
/// are rejected by the caller's finiteness checks with the text quoted).
ParseStatus parseNumber(const std::string& field, double& value) {
  const char* b = field.data();
  const char* e = b + field.size();
  if (b != e && *b == '+') ++b;  // from_chars does not take a leading '+'
  if (b == e) return ParseStatus::NotANumber;
  const auto res = std::from_chars(b, e, value);
  if (res.ec == std::errc::result_out_of_range) return ParseStatus::OutOfRange;
  if (res.ec != std::errc() || res.ptr != e) return ParseStatus::NotANumber;
  return ParseStatus::Ok;
}

std::string columnList(int dim, bool optionalVolume) {
  std::string s;
  for (int k = 0; k < dim; ++k) s += std::string(k ? ", " : "") + kAxisNames[k];
  return s + (optionalVolume ? "[, volume]" : ", volume");
}

}  // namespace

ParticleSet makeUniformGrid(int dim, std::array<double, 3> lo, std::array<double, 3> hi,
                            std::array<std::int64_t, 3> n) {
  checkGrid("makeUniformGrid", dim, lo, hi, n, 2);
  ParticleSet ps;
  ps.dim = dim;
  std::vector<double> axis[3];
  double h[3] = {0, 0, 0}, volume = 1;
  for (int k = 0; k < dim; ++k) {
    h[k] = (hi[k] - lo[k]) / static_cast<double>(n[k] - 1);
    volume *= h[k];
    axis[k].resize(static_cast<std::size_t>(n[k]));
    axis[k] = nodalAxis(lo[k], hi[k], n[k]);
  }
  fillTensor(ps, axis, volume);
  ps.spacing = gridSpacing(dim, h);
  ps.description = "uniform grid " + gridText(dim, lo, hi, n);
  return ps;
}

ParticleSet makeCellGrid(int dim, std::array<double, 3> lo, std::array<double, 3> hi,
                         std::array<std::int64_t, 3> n) {
  checkGrid("makeCellGrid", dim, lo, hi, n, 1);
  ParticleSet ps;
  ps.dim = dim;
  std::vector<double> axis[3];
  double h[3] = {0, 0, 0}, volume = 1;
  for (int k = 0; k < dim; ++k) {
    h[k] = (hi[k] - lo[k]) / static_cast<double>(n[k]);
    volume *= h[k];
    axis[k] = cellAxis(lo[k], hi[k], n[k]);
  }
  fillTensor(ps, axis, volume);
  ps.spacing = gridSpacing(dim, h);
  ps.description = "cell-centred grid " + gridText(dim, lo, hi, n);
  return ps;
}

ParticleSet makeDiskGrid(int dim, double radius, std::int64_t n_across) {
  checkDim("makeDiskGrid", dim);
  if (!(radius > 0 && std::isfinite(radius)))
    throw std::invalid_argument("makeDiskGrid: radius = " + formatNumber(radius) + " must be positive and finite");
  if (n_across < 2)
    throw std::invalid_argument("makeDiskGrid: n_across = " + std::to_string(n_across) + " must be >= 2");
  const double h = 2 * radius / static_cast<double>(n_across - 1);
  const std::vector<double> axis = nodalAxis(-radius, radius, n_across);
  ParticleSet ps;
  ps.dim = dim;
  // Points on the circle itself (e.g. (R, 0)) are kept: allow rounding in |x|^2 <= R^2.
  const double r2max = radius * radius * (1 + 1e-12);
  std::int64_t idx[3] = {0, 0, 0};
  const std::int64_t total = dim == 1 ? n_across : dim == 2 ? n_across * n_across : n_across * n_across * n_across;
  for (std::int64_t p = 0; p < total; ++p) {
    double r2 = 0;
    for (int k = 0; k < dim; ++k) r2 += axis[idx[k]] * axis[idx[k]];
    if (r2 <= r2max)
      for (int k = 0; k < dim; ++k) ps.coords.push_back(axis[idx[k]]);
    for (int k = 0; k < dim; ++k) {
      if (++idx[k] < n_across) break;
      idx[k] = 0;
    }
  }
  const std::size_t np = ps.coords.size() / dim;
  ps.volumes.assign(np, std::pow(h, dim));
  ps.spacing = h;
  ps.description = std::string(dim == 2 ? "disk" : dim == 3 ? "ball" : "segment") + " grid |x| <= " +
                   formatNumber(radius) + ", " + std::to_string(n_across) + " points across, h = " + formatNumber(h) +
                   " (" + std::to_string(np) + " points)";
  return ps;
}

ParticleSet readParticleCsv(const std::string& path, int dim, double default_volume) {
  checkDim("readParticleCsv", dim);
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open particle file (" + std::strerror(errno) + ")");
  const bool optionalVolume = default_volume > 0;
  if (optionalVolume && !std::isfinite(default_volume))
    throw std::invalid_argument(path + ": default volume " + formatNumber(default_volume) + " is not finite");
  ParticleSet ps;
  ps.dim = dim;
  std::vector<std::int64_t> lineOf;  // line number of each point, for the duplicate message
  std::string line;
  std::int64_t lineNo = 0;
  bool seenContent = false;
  std::vector<std::string> fields;
  while (std::getline(in, line)) {
    ++lineNo;
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    line = trim(line);
    if (line.empty()) continue;
    fields.clear();
    std::size_t start = 0;
    while (true) {
      const auto comma = line.find(',', start);
      fields.push_back(trim(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start)));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    const std::string where = path + ":" + std::to_string(lineNo) + ": ";
    double values[4];
    if (!seenContent) {
      seenContent = true;
      // A header is a first line none of whose fields is a number ("x,y,volume"); a data line
      // with a typo ("1.0abc,2,3") is not silently taken for one.
      bool anyNumber = false;
      for (const auto& f : fields) anyNumber = anyNumber || parseNumber(f, values[0]) == ParseStatus::Ok;
      if (!anyNumber) continue;
    }
    const std::size_t nf = fields.size();
    if (!(nf == static_cast<std::size_t>(dim) + 1 || (optionalVolume && nf == static_cast<std::size_t>(dim)))) {
      throw std::invalid_argument(where + "expected " +
                                  (optionalVolume ? std::to_string(dim) + " or " : std::string()) +
                                  std::to_string(dim + 1) + " numbers (" + columnList(dim, optionalVolume) +
                                  "), got " + std::to_string(nf));
    }
    for (std::size_t f = 0; f < nf; ++f) {
      const auto st = parseNumber(fields[f], values[f]);
      if (fields[f].empty())
        throw std::invalid_argument(where + "field " + std::to_string(f + 1) + " is empty");
      if (st == ParseStatus::NotANumber)
        throw std::invalid_argument(where + "'" + fields[f] + "' is not a number");
      if (st == ParseStatus::OutOfRange)
        throw std::invalid_argument(where + "'" + fields[f] + "' is out of the range of double");
      if (f < static_cast<std::size_t>(dim) && !std::isfinite(values[f]))
        throw std::invalid_argument(where + "coordinate '" + fields[f] + "' is not finite");
    }
    const double volume = nf > static_cast<std::size_t>(dim) ? values[dim] : default_volume;
    if (!(volume > 0 && std::isfinite(volume)))
      throw std::invalid_argument(where + "volume '" + fields[dim] + "' must be positive and finite");
    for (int k = 0; k < dim; ++k) ps.coords.push_back(values[k]);
    ps.volumes.push_back(volume);
    lineOf.push_back(lineNo);
  }
  if (in.bad()) throw std::runtime_error(path + ": read error");
  if (ps.volumes.empty()) throw std::invalid_argument(path + ": no points");
  const auto dup = findDuplicate(ps.coords, dim);
  if (dup.first >= 0)
    throw std::invalid_argument(path + ": duplicate point " + formatPoint(&ps.coords[dup.first * dim], dim) +
                                " at lines " + std::to_string(lineOf[dup.first]) + " and " +
                                std::to_string(lineOf[dup.second]));
  const double meanV = std::accumulate(ps.volumes.begin(), ps.volumes.end(), 0.0) / ps.volumes.size();
  ps.spacing = std::pow(meanV, 1.0 / dim);
  ps.description = "particles from " + path + " (" + std::to_string(ps.volumes.size()) + " points)";
  return ps;
}

void writeParticleCsv(const std::string& path, const ParticleSet& ps) {
  validateParticleSet(ps, "writeParticleCsv(" + path + ")");
  std::ofstream out(path);
  if (!out) throw std::runtime_error(path + ": cannot open for writing (" + std::strerror(errno) + ")");
  for (int k = 0; k < ps.dim; ++k) out << kAxisNames[k] << ",";
  out << "volume\n";
  for (std::int64_t i = 0; i < ps.size(); ++i) {
    for (int k = 0; k < ps.dim; ++k) out << formatNumber(ps.coords[i * ps.dim + k]) << ",";
    out << formatNumber(ps.volumes[i]) << "\n";
  }
  out.flush();
  if (!out) throw std::runtime_error(path + ": write error");
}

void validateParticleSet(const ParticleSet& ps, const std::string& what) {
  if (ps.dim < 1 || ps.dim > 3)
    throw std::invalid_argument(what + ": dim = " + std::to_string(ps.dim) + " is not 1, 2 or 3");
  const int dim = ps.dim;
  if (ps.coords.size() != ps.volumes.size() * static_cast<std::size_t>(dim))
    throw std::invalid_argument(what + ": " + std::to_string(ps.coords.size()) + " coordinates do not match " +
                                std::to_string(ps.volumes.size()) + " volumes in dimension " + std::to_string(dim) +
                                " (expected " + std::to_string(ps.volumes.size() * dim) + ")");
  if (ps.volumes.empty()) throw std::invalid_argument(what + ": no points");
  const std::int64_t n = ps.size();
  for (std::int64_t i = 0; i < n; ++i) {
    for (int k = 0; k < dim; ++k) {
      const double x = ps.coords[i * dim + k];
      if (!std::isfinite(x))
        throw std::invalid_argument(what + ": point " + std::to_string(i) + ": coordinate " + kAxisNames[k] +
                                    " = " + formatNumber(x) + " is not finite");
    }
    const double v = ps.volumes[i];
    if (!(v > 0 && std::isfinite(v)))
      throw std::invalid_argument(what + ": point " + std::to_string(i) + ": volume " + formatNumber(v) +
                                  " must be positive and finite");
  }
  if (!(ps.spacing >= 0 && std::isfinite(ps.spacing)))
    throw std::invalid_argument(what + ": spacing = " + formatNumber(ps.spacing) + " must be finite and >= 0");
  const auto dup = findDuplicate(ps.coords, dim);
  if (dup.first >= 0)
    throw std::invalid_argument(what + ": duplicate point " + formatPoint(&ps.coords[dup.first * dim], dim) +
                                " at indices " + std::to_string(dup.first) + " and " + std::to_string(dup.second));
}

}  // namespace frach2
