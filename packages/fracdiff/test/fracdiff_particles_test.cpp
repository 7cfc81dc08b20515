// Tests of the particle sets: grids, disk, CSV reading (every error case, message checked),
// writing, and validation.
#include "FracH2_ParticleSet.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <stdexcept>
#include <string>
#include <unistd.h>

namespace {

using frach2::ParticleSet;

double sum(const std::vector<double>& v) { return std::accumulate(v.begin(), v.end(), 0.0); }

TEST(Grids, UniformNodalGrid) {
  const auto ps = frach2::makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {81, 81, 0});
  EXPECT_EQ(ps.dim, 2);
  EXPECT_EQ(ps.size(), 81 * 81);
  EXPECT_EQ(ps.coords.size(), 2u * 81 * 81);
  EXPECT_DOUBLE_EQ(ps.spacing, 0.1);
  EXPECT_DOUBLE_EQ(ps.volumes[0], 0.01);
  // Ordering x fastest; both ends included exactly; node 40 is exactly 0.
  EXPECT_EQ(ps.coords[0], -4.0);
  EXPECT_EQ(ps.coords[1], -4.0);
  EXPECT_EQ(ps.coords[2 * 1], -4.0 + 0.1);
  EXPECT_EQ(ps.coords[2 * 1 + 1], -4.0);
  EXPECT_EQ(ps.coords[2 * 80], 4.0);
  EXPECT_EQ(ps.coords[2 * 81 + 1], -4.0 + 0.1);
  EXPECT_EQ(ps.coords[2 * (81 * 81 - 1)], 4.0);
  EXPECT_EQ(ps.coords[2 * (81 * 81 - 1) + 1], 4.0);
  EXPECT_EQ(ps.coords[2 * 40], 0.0);
  // The nodal sum of volumes is (8 + h)^2 (each node carries h^2); the description says what it is.
  EXPECT_NEAR(sum(ps.volumes), 8.1 * 8.1, 1e-10);
  EXPECT_EQ(ps.description, "uniform grid 81x81 on [-4,4]^2");
  // Symmetric about 0 to the ulp: x_i = -x_{n-1-i}.
  for (int i = 0; i < 81; ++i) EXPECT_EQ(ps.coords[2 * i], -ps.coords[2 * (80 - i)]);
  EXPECT_NO_THROW(frach2::validateParticleSet(ps, "grid"));
}

TEST(Grids, AnisotropicAnd1D3D) {
  const auto g1 = frach2::makeUniformGrid(1, {0, 0, 0}, {1, 0, 0}, {11, 0, 0});
  EXPECT_EQ(g1.size(), 11);
  EXPECT_DOUBLE_EQ(g1.spacing, 0.1);
  EXPECT_EQ(g1.description, "uniform grid 11 on [0,1]");
  const auto g3 = frach2::makeUniformGrid(3, {0, 0, 0}, {1, 2, 3}, {3, 5, 7});
  EXPECT_EQ(g3.size(), 3 * 5 * 7);
  EXPECT_DOUBLE_EQ(g3.volumes[0], 0.5 * 0.5 * 0.5);
  EXPECT_DOUBLE_EQ(g3.spacing, 0.5);
  EXPECT_EQ(g3.description, "uniform grid 3x5x7 on [0,1]x[0,2]x[0,3]");
  // Last point: (1, 2, 3); point 1 is (0.5, 0, 0); point 3 is (0, 0.5, 0).
  EXPECT_EQ(g3.coords[3 * 104 + 0], 1.0);
  EXPECT_EQ(g3.coords[3 * 104 + 1], 2.0);
  EXPECT_EQ(g3.coords[3 * 104 + 2], 3.0);
  EXPECT_EQ(g3.coords[3 * 1 + 0], 0.5);
  EXPECT_EQ(g3.coords[3 * 3 + 1], 0.5);
  const auto an = frach2::makeUniformGrid(2, {0, 0, 0}, {1, 4, 0}, {11, 11, 0});
  EXPECT_NEAR(an.spacing, std::sqrt(0.1 * 0.4), 1e-15);  // geometric mean when h_k differ
  EXPECT_NEAR(an.volumes[0], 0.04, 1e-15);
}

TEST(Grids, CellCentredGrid) {
  const auto ps = frach2::makeCellGrid(2, {-4, -4, 0}, {4, 4, 0}, {41, 41, 0});
  EXPECT_EQ(ps.size(), 41 * 41);
  EXPECT_DOUBLE_EQ(ps.spacing, 8.0 / 41);  // case2_dense_summary.csv "cell" rows: h = 0.195121951219512
  EXPECT_NEAR(ps.spacing, 0.195121951219512, 1e-15);
  EXPECT_NEAR(sum(ps.volumes), 64.0, 1e-11);  // cells tile the box exactly
  EXPECT_DOUBLE_EQ(ps.coords[0], -4 + 4.0 / 41);
  EXPECT_EQ(ps.coords[2 * 20], 0.0);  // the middle cell is centred at 0
  EXPECT_DOUBLE_EQ(ps.coords[2 * 40], 4 - 4.0 / 41);
  EXPECT_EQ(ps.description, "cell-centred grid 41x41 on [-4,4]^2");
  const auto c1 = frach2::makeCellGrid(1, {0, 0, 0}, {1, 0, 0}, {1, 0, 0});
  EXPECT_EQ(c1.size(), 1);
  EXPECT_EQ(c1.coords[0], 0.5);
}

TEST(Grids, RejectBadArguments) {
  EXPECT_THROW(frach2::makeUniformGrid(0, {0, 0, 0}, {1, 1, 1}, {2, 2, 2}), std::invalid_argument);
  EXPECT_THROW(frach2::makeUniformGrid(2, {0, 0, 0}, {1, 1, 1}, {1, 2, 2}), std::invalid_argument);
  EXPECT_THROW(frach2::makeUniformGrid(2, {0, 1, 0}, {1, 1, 1}, {2, 2, 2}), std::invalid_argument);
  EXPECT_THROW(frach2::makeUniformGrid(2, {0, NAN, 0}, {1, 1, 1}, {2, 2, 2}), std::invalid_argument);
  EXPECT_THROW(frach2::makeCellGrid(2, {0, 0, 0}, {1, 1, 1}, {0, 2, 2}), std::invalid_argument);
  EXPECT_THROW(frach2::makeDiskGrid(2, 0.0, 11), std::invalid_argument);
  EXPECT_THROW(frach2::makeDiskGrid(2, 1.0, 1), std::invalid_argument);
  try {
    frach2::makeUniformGrid(3, {0, 0, 0}, {1, 1, 1}, {3, 3, 1});
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("n[2] = 1 must be >= 2"), std::string::npos) << e.what();
  }
  // Only the first dim entries matter.
  EXPECT_NO_THROW(frach2::makeUniformGrid(1, {0, NAN, NAN}, {1, NAN, NAN}, {5, 0, 0}));
}

TEST(Grids, DiskGrid) {
  const double R = 4.0;
  for (std::int64_t n : {41, 81, 161}) {
    const auto ps = frach2::makeDiskGrid(2, R, n);
    const double h = 2 * R / (n - 1);
    EXPECT_DOUBLE_EQ(ps.spacing, h);
    EXPECT_DOUBLE_EQ(ps.volumes[0], h * h);
    const double expect = M_PI * R * R / (h * h);
    // Gauss circle problem: the count is pi R^2/h^2 + O(R/h).
    EXPECT_NEAR(static_cast<double>(ps.size()), expect, 4 * (2 * R / h)) << "n " << n;
    for (std::int64_t i = 0; i < ps.size(); ++i) {
      const double x = ps.coords[2 * i], y = ps.coords[2 * i + 1];
      ASSERT_LE(x * x + y * y, R * R * (1 + 1e-12));
    }
    // Points on the circle are included: (R, 0), (0, R), (-R, 0), (0, -R).
    int onAxes = 0;
    for (std::int64_t i = 0; i < ps.size(); ++i) {
      const double x = ps.coords[2 * i], y = ps.coords[2 * i + 1];
      onAxes += (std::fabs(x) == R && y == 0) || (x == 0 && std::fabs(y) == R);
    }
    EXPECT_EQ(onAxes, 4);
    EXPECT_NO_THROW(frach2::validateParticleSet(ps, "disk"));
  }
  const auto ball = frach2::makeDiskGrid(3, 1.0, 21);
  EXPECT_NEAR(static_cast<double>(ball.size()), 4.0 / 3 * M_PI / std::pow(0.1, 3), 0.05 * 4189);
  EXPECT_EQ(frach2::makeDiskGrid(1, 1.0, 11).size(), 11);
}

// --- CSV -------------------------------------------------------------------------------------------

/// A temporary file that removes itself.
class TempFile {
 public:
  explicit TempFile(const std::string& content, const std::string& name = "particles.csv") {
    char dir[] = "/tmp/fracdiff_test_XXXXXX";
    dir_ = mkdtemp(dir);
    path_ = dir_ + "/" + name;
    std::ofstream(path_) << content;
  }
  ~TempFile() {
    std::remove(path_.c_str());
    rmdir(dir_.c_str());
  }
  const std::string& path() const { return path_; }

 private:
  std::string dir_, path_;
};

/// The message of the exception thrown by readParticleCsv on `content` (or "no exception").
std::string csvError(const std::string& content, int dim = 2, double defaultVolume = 0, std::string* path = nullptr) {
  TempFile f(content);
  if (path) *path = f.path();
  try {
    frach2::readParticleCsv(f.path(), dim, defaultVolume);
  } catch (const std::invalid_argument& e) {
    return e.what();
  } catch (const std::runtime_error& e) {
    return std::string("runtime_error: ") + e.what();
  }
  return "no exception";
}

::testing::AssertionResult contains(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "'" << text << "' does not contain '" << part << "'";
}

TEST(ParticleCsv, ReadsPointsHeaderCommentsAndBlankLines) {
  TempFile f("# particles for a test\n"
             "x, y, volume\n"
             "\n"
             "0.0, 0.0, 0.25   # the origin\n"
             "0.5,0,0.25\n"
             "  +1e-1 , -0.5 , 2.5e-1\n"
             "0.5,0.5,0.25\r\n");
  const auto ps = frach2::readParticleCsv(f.path(), 2);
  ASSERT_EQ(ps.size(), 4);
  EXPECT_EQ(ps.dim, 2);
  EXPECT_EQ(ps.coords[2 * 2], 0.1);
  EXPECT_EQ(ps.coords[2 * 2 + 1], -0.5);
  EXPECT_EQ(ps.coords[2 * 3 + 1], 0.5);
  EXPECT_EQ(ps.volumes[3], 0.25);
  EXPECT_DOUBLE_EQ(ps.spacing, 0.5);  // mean(V)^(1/d)
  EXPECT_TRUE(contains(ps.description, "4 points"));
  EXPECT_NO_THROW(frach2::validateParticleSet(ps, f.path()));
}

TEST(ParticleCsv, DefaultVolume) {
  TempFile f("1\n2,0.5\n3\n");
  const auto ps = frach2::readParticleCsv(f.path(), 1, 0.1);
  ASSERT_EQ(ps.size(), 3);
  EXPECT_EQ(ps.volumes[0], 0.1);
  EXPECT_EQ(ps.volumes[1], 0.5);
  EXPECT_EQ(ps.volumes[2], 0.1);
  EXPECT_NEAR(ps.spacing, 0.7 / 3, 1e-15);
}

TEST(ParticleCsv, ErrorMessagesNameFileAndLine) {
  std::string path;
  // Wrong number of fields, with the expected columns spelled out.
  EXPECT_TRUE(contains(csvError("x,y,volume\n0,0,1\n1,1\n", 2, 0, &path), ":3: expected 3 numbers (x, y, volume), got 2"));
  std::string msg = csvError("0,0,1\n1,1\n", 2, 0, &path);
  EXPECT_TRUE(contains(msg, path + ":2: "));
  EXPECT_TRUE(contains(csvError("0,0,0,1,5\n", 3), ":1: expected 4 numbers (x, y, z, volume), got 5"));
  EXPECT_TRUE(contains(csvError("0,0,1,2\n", 2, 0.5), ":1: expected 2 or 3 numbers (x, y[, volume]), got 4"));
  // Non-finite coordinates, quoted as written.
  EXPECT_TRUE(contains(csvError("0,0,1\n1,1,1\n2,2,1\n3,3,1\nnan,0.5,1\n"), ":5: coordinate 'nan' is not finite"));
  EXPECT_TRUE(contains(csvError("0,inf,1\n"), ":1: coordinate 'inf' is not finite"));
  // Trailing garbage and other non-numbers.
  EXPECT_TRUE(contains(csvError("0,0,1\n1.0abc,2,1\n"), ":2: '1.0abc' is not a number"));
  EXPECT_TRUE(contains(csvError("0,0,1\n1,2,one\n"), ":2: 'one' is not a number"));
  EXPECT_TRUE(contains(csvError("0,0,1\n1,2 3,1\n"), ":2: '2 3' is not a number"));
  EXPECT_TRUE(contains(csvError("0,,1\n"), ":1: field 2 is empty"));
  EXPECT_TRUE(contains(csvError("0,1e999,1\n"), ":1: '1e999' is out of the range of double"));
  // A typo on the first line is not taken for a header.
  EXPECT_TRUE(contains(csvError("1.0abc,2,1\n0,0,1\n"), ":1: '1.0abc' is not a number"));
  // A header is only allowed first.
  EXPECT_TRUE(contains(csvError("0,0,1\nx,y,volume\n"), ":2: 'x' is not a number"));
  // Volumes: missing (no default), non-positive, non-finite.
  EXPECT_TRUE(contains(csvError("0,0\n"), ":1: expected 3 numbers (x, y, volume), got 2"));
  EXPECT_TRUE(contains(csvError("0,0,0\n"), ":1: volume '0' must be positive and finite"));
  EXPECT_TRUE(contains(csvError("0,0,-1\n"), ":1: volume '-1' must be positive and finite"));
  EXPECT_TRUE(contains(csvError("0,0,nan\n"), ":1: volume 'nan' must be positive and finite"));
  // Duplicates: both line numbers (the first duplicate pair in file order), the point itself.
  const std::string dupContent = "# header comment\nx,y,volume\n0.5,0.5,1\n0,0,1\n1,0,1\n0,1,1\n1,1,1\n0.25,0.25,1\n"
                                 "0.5,0.5,1\n0,0,1\n";
  msg = csvError(dupContent, 2, 0, &path);
  EXPECT_TRUE(contains(msg, path + ": duplicate point (0.5, 0.5) at lines 3 and 9"));
  EXPECT_TRUE(contains(csvError("0,0,1\n-0,0,1\n"), "duplicate point (0, 0) at lines 1 and 2"));
  // No points at all.
  msg = csvError("", 2, 0, &path);
  EXPECT_TRUE(contains(msg, path + ": no points"));
  msg = csvError("# only a comment\nx,y,volume\n\n", 2, 0, &path);
  EXPECT_TRUE(contains(msg, path + ": no points"));
  // Messages are one line.
  EXPECT_EQ(csvError(dupContent).find('\n'), std::string::npos);
}

TEST(ParticleCsv, MissingFileIsAnError) {
  try {
    frach2::readParticleCsv("/nonexistent/dir/particles.csv", 2);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_TRUE(contains(e.what(), "/nonexistent/dir/particles.csv: cannot open particle file"));
  }
  // A directory is not readable as a file either.
  EXPECT_THROW(frach2::readParticleCsv("/tmp", 2), std::runtime_error);
  EXPECT_THROW(frach2::readParticleCsv("/tmp/x.csv", 5), std::invalid_argument);
}

TEST(ParticleCsv, WriteReadRoundTrip) {
  const auto ps = frach2::makeDiskGrid(2, 1.0, 13);
  TempFile f("");
  frach2::writeParticleCsv(f.path(), ps);
  const auto back = frach2::readParticleCsv(f.path(), 2);
  EXPECT_EQ(back.coords, ps.coords);
  EXPECT_EQ(back.volumes, ps.volumes);
  EXPECT_NEAR(back.spacing, ps.spacing, 1e-15);
}

// --- validation ------------------------------------------------------------------------------------

std::string validationError(const ParticleSet& ps) {
  try {
    frach2::validateParticleSet(ps, "my set");
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "no exception";
}

TEST(Validation, RejectsBadSets) {
  ParticleSet ps;
  ps.dim = 2;
  ps.coords = {0, 0, 1, 0, 0, 1};
  ps.volumes = {1, 1, 1};
  ps.spacing = 1;
  EXPECT_EQ(validationError(ps), "no exception");
  auto bad = ps;
  bad.dim = 4;
  EXPECT_TRUE(contains(validationError(bad), "my set: dim = 4 is not 1, 2 or 3"));
  bad = ps;
  bad.dim = 3;
  EXPECT_TRUE(contains(validationError(bad), "my set: 6 coordinates do not match 3 volumes in dimension 3"));
  bad = ps;
  bad.coords.clear();
  bad.volumes.clear();
  EXPECT_TRUE(contains(validationError(bad), "my set: no points"));
  bad = ps;
  bad.coords[3] = NAN;
  EXPECT_TRUE(contains(validationError(bad), "my set: point 1: coordinate y = nan is not finite"));
  bad = ps;
  bad.coords[4] = -INFINITY;
  EXPECT_TRUE(contains(validationError(bad), "my set: point 2: coordinate x = -inf is not finite"));
  bad = ps;
  bad.volumes[2] = 0;
  EXPECT_TRUE(contains(validationError(bad), "my set: point 2: volume 0 must be positive and finite"));
  bad = ps;
  bad.volumes[0] = NAN;
  EXPECT_TRUE(contains(validationError(bad), "my set: point 0: volume nan"));
  bad = ps;
  bad.coords.insert(bad.coords.end(), {1, 0, 0.5, 0.5, 0, 1});
  bad.volumes.insert(bad.volumes.end(), {1, 1, 1});
  EXPECT_TRUE(contains(validationError(bad), "my set: duplicate point (1, 0) at indices 1 and 3"));
  bad = ps;
  bad.spacing = NAN;
  EXPECT_TRUE(contains(validationError(bad), "my set: spacing = nan"));
}

TEST(Validation, DuplicateSearchScales) {
  // 10^6 points (a 1000x1000 grid) plus one duplicate at the end: found by sorting, quickly.
  auto ps = frach2::makeUniformGrid(2, {0, 0, 0}, {1, 1, 0}, {1000, 1000, 0});
  EXPECT_NO_THROW(frach2::validateParticleSet(ps, "grid"));
  ps.coords.push_back(ps.coords[2 * 123456]);
  ps.coords.push_back(ps.coords[2 * 123456 + 1]);
  ps.volumes.push_back(1e-6);
  EXPECT_TRUE(contains(validationError(ps), "at indices 123456 and 1000000"));
}

}  // namespace
