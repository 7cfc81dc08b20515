// FracH2_ParticleSet.hpp -- particle sets (positions x_i, volumes V_i) for the particle
// discretisation of the paper (§2.2): uniform nodal grids, cell-centred grids, the disk of
// Fig. 2, and CSV files.  Host only.
//
// Errors are one-line std::invalid_argument / std::runtime_error messages naming the input
// (for files "path:line: what"), never exit().
#ifndef FRACH2_PARTICLESET_HPP
#define FRACH2_PARTICLESET_HPP

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace frach2 {

struct ParticleSet {
  int dim = 0;
  std::vector<double> coords;   ///< point-major: coords[i*dim + k]
  std::vector<double> volumes;  ///< V_i
  /// Characteristic spacing h (the smoothing length is s = 2h): the grid spacing for grids (the
  /// geometric mean V^(1/d) if the spacings differ per dimension); for CSV input mean(V)^(1/d).
  double spacing = 0;
  std::string description;  ///< e.g. "uniform grid 81x81 on [-4,4]^2"
  std::int64_t size() const { return static_cast<std::int64_t>(volumes.size()); }
};

/// Nodal grid: n[k] >= 2 points in dimension k including both ends lo[k] and hi[k],
/// h_k = (hi-lo)/(n-1), V = prod h_k; ordering x fastest.  Entries k >= dim are ignored.
ParticleSet makeUniformGrid(int dim, std::array<double, 3> lo, std::array<double, 3> hi,
                            std::array<std::int64_t, 3> n);

/// Cell-centred grid: n[k] >= 1 cells of width h_k = (hi-lo)/n, points at the cell centres
/// lo + (i + 1/2) h_k, V = prod h_k; ordering x fastest.
ParticleSet makeCellGrid(int dim, std::array<double, 3> lo, std::array<double, 3> hi,
                         std::array<std::int64_t, 3> n);

/// The points of the nodal grid x_i = -R + i h, h = 2R/(n_across-1), that lie in the ball
/// |x| <= R (the disk for dim = 2, paper Fig. 2; also a segment / ball for dim = 1 / 3);
/// V = h^dim.  n_across >= 2.
ParticleSet makeDiskGrid(int dim, double radius, std::int64_t n_across);

/// Reads "x[,y[,z]][,volume]" lines (dim coordinates, then the volume).  A first non-comment
/// line whose first field is not a number is a header; '#' starts a comment; blank lines are
/// skipped; fields are comma separated (spaces around them allowed).  If default_volume > 0 the
/// volume column may be omitted on any line; if default_volume <= 0 it is required.
/// Throws std::runtime_error if the file cannot be read, std::invalid_argument (message
/// "path:line: ...") for malformed numbers, wrong field counts, non-finite coordinates,
/// non-positive volumes, duplicate points ("path: duplicate point (x, y) at lines 3 and 9") and
/// an empty file ("path: no points").  spacing = mean(V)^(1/dim).
ParticleSet readParticleCsv(const std::string& path, int dim, double default_volume = 0);

/// Writes a particle set in the format readParticleCsv reads (header "x,y,volume"), with
/// round-trip precision.  Throws std::runtime_error if the file cannot be written.
void writeParticleCsv(const std::string& path, const ParticleSet& particles);

/// Throws std::invalid_argument (message starting with `what`) unless: dim in {1,2,3};
/// coords.size() == dim * volumes.size(); at least one point; every coordinate finite; every
/// volume positive and finite; no two points equal (exact duplicates, found by sorting,
/// O(N log N)); spacing finite and >= 0.
void validateParticleSet(const ParticleSet& particles, const std::string& what);

}  // namespace frach2

#endif
