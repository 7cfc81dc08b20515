// Helpers shared by the fracdiff tests: reading the numeric reference CSVs.
#ifndef FRACDIFF_TEST_UTILS_HPP
#define FRACDIFF_TEST_UTILS_HPP

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace fracdiff_test {

inline std::string referencePath(const std::string& name) { return std::string(FRACH2_REFERENCE_DIR) + "/" + name; }

/// Rows of a numeric CSV with one header line.  Non-numeric fields (e.g. "nodal") are NaN.
inline std::vector<std::vector<double>> readReferenceCsv(const std::string& name,
                                                         std::vector<std::string>* header = nullptr) {
  std::ifstream in(referencePath(name));
  EXPECT_TRUE(in.good()) << "cannot open " << referencePath(name);
  std::vector<std::vector<double>> rows;
  std::string line;
  bool first = true;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::vector<std::string> fields;
    std::stringstream ss(line);
    std::string f;
    while (std::getline(ss, f, ',')) fields.push_back(f);
    if (first) {
      first = false;
      if (header) *header = fields;
      continue;
    }
    std::vector<double> row;
    for (const auto& v : fields) {
      char* end = nullptr;
      const double x = std::strtod(v.c_str(), &end);
      row.push_back(end != v.c_str() && *end == '\0' ? x : std::nan(""));
    }
    rows.push_back(row);
  }
  return rows;
}

}  // namespace fracdiff_test

#endif
