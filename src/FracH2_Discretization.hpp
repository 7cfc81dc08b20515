// The particles and the kernel scaling of one frach2 run (Discretization/...), built from the
// parameters, and the point queries the problems use.  Internal to the application (included by
// FracH2_Problems.cpp only).
#pragma once

#include "FracH2_FundamentalSolution.hpp"
#include "FracH2_ParticleSet.hpp"

#include <Teuchos_ParameterList.hpp>

#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>

namespace frach2 {
namespace app {

/// The particles and the kernel scaling of one run.
struct Discretization {
  ParticleSet particles;
  int dim = 2;
  double alpha = 1.5;
  double domainHalfWidth = 0;
  double h = 0;  ///< particle spacing
  double s = 0;  ///< smoothing length
  std::string particleKind;
};

inline double automaticHalfWidth(const std::string& problem, const Teuchos::ParameterList& p, double alpha) {
  if (problem == "Case 1 transient")
    return 4.0 * std::pow(p.sublist("Case 1").get<double>("Final time"), 1.0 / alpha) * R_alpha(alpha);
  if (problem == "Operator check") return 1.0;
  return 4.0;
}

inline Discretization makeDiscretization(const Teuchos::ParameterList& p) {
  const auto& d = p.sublist("Discretization");
  Discretization disc;
  disc.dim = d.get<int>("Dimension");
  disc.alpha = d.get<double>("Alpha");
  disc.particleKind = d.get<std::string>("Particles");
  const std::string problem = p.get<std::string>("Problem");
  disc.domainHalfWidth = d.get<double>("Domain half-width");
  if (disc.domainHalfWidth == 0) disc.domainHalfWidth = automaticHalfWidth(problem, p, disc.alpha);
  const double D = disc.domainHalfWidth;
  const std::int64_t nx = d.get<int>("Nx");
  std::array<double, 3> lo{-D, -D, -D}, hi{D, D, D};
  std::array<std::int64_t, 3> n{nx, nx, nx};
  if (disc.particleKind == "Grid") {
    disc.particles = d.get<std::string>("Grid") == "Cell" ? makeCellGrid(disc.dim, lo, hi, n)
                                                          : makeUniformGrid(disc.dim, lo, hi, n);
  } else if (disc.particleKind == "Disk") {
    if (disc.dim != 2)
      throw std::invalid_argument("Discretization/Particles = Disk needs Dimension = 2, got " +
                                  std::to_string(disc.dim));
    disc.particles = makeDiskGrid(2, D, nx);
  } else {
    const std::string file = d.get<std::string>("Particle file");
    if (file.empty())
      throw std::invalid_argument("Discretization/Particles = File needs Discretization/Particle file");
    disc.particles = readParticleCsv(file, disc.dim, d.get<double>("Particle volume"));
  }
  validateParticleSet(disc.particles, disc.particleKind == "File" ? d.get<std::string>("Particle file")
                                                                  : std::string("particle set"));
  disc.h = disc.particles.spacing;
  disc.s = d.get<double>("Smoothing ratio") * disc.h;
  return disc;
}

inline const double* point(const Discretization& disc, std::int64_t i) {
  return disc.particles.coords.data() + i * disc.dim;
}

inline double norm2(const double* x, int dim) {
  double r = 0;
  for (int k = 0; k < dim; ++k) r += x[k] * x[k];
  return std::sqrt(r);
}

inline std::int64_t nearestToOrigin(const Discretization& disc) {
  std::int64_t best = 0;
  double bestR = std::numeric_limits<double>::infinity();
  for (std::int64_t i = 0; i < disc.particles.size(); ++i) {
    const double r = norm2(point(disc, i), disc.dim);
    if (r < bestR) { bestR = r; best = i; }
  }
  return best;
}


}  // namespace app
}  // namespace frach2
