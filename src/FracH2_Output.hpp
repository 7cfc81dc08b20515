// Output of the frach2 application: a small ordered JSON writer for the summary, the
// CSV profile along y = 0 and a legacy VTK file of the particle field (ParaView opens
// it).  Files are written to a temporary name and renamed, so a failed run never
// leaves a partial file behind.
#pragma once

#include <deque>
#include <map>
#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace frach2 {
namespace app {

/// An ordered JSON object of numbers, strings, booleans and nested objects.
class JsonObject {
 public:
  JsonObject& set(const std::string& key, double v);
  JsonObject& set(const std::string& key, long long v);
  JsonObject& set(const std::string& key, int v) { return set(key, static_cast<long long>(v)); }
  JsonObject& set(const std::string& key, bool v);
  JsonObject& set(const std::string& key, const std::string& v);
  JsonObject& set(const std::string& key, const char* v) { return set(key, std::string(v)); }
  JsonObject& object(const std::string& key);  ///< nested object (created on first use)
  std::string str(int indent = 0) const;
  /// The number stored under `key` ("a/b" reaches into nested objects); throws if absent.
  double number(const std::string& key) const;
  /// The raw encoded value under `key` (strings keep their quotes); throws if absent.
  std::string encoded(const std::string& key) const;

 private:
  std::vector<std::pair<std::string, std::string>> scalars_;  // key -> encoded value
  std::deque<std::pair<std::string, JsonObject>> objects_;  // deque: references to nested objects stay valid
  std::vector<std::pair<bool, std::size_t>> order_;  // (isObject, index)
};

/// Writes `content` to `path` atomically (temporary file + rename).
void writeFileAtomically(const std::string& path, const std::string& content);

/// The field along the line y = 0 (z = 0) as CSV "x,u" on rank 0: coords point-major (N x dim),
/// values per point; with `exact` (a function of the point), a third column "exact" (Case 1:
/// the fundamental solution at t_f, for the paper's Fig. 10).
std::string profileCsv(int dim, const std::vector<double>& coords, const std::vector<double>& u, double h,
                       const std::function<double(const double*)>& exact = nullptr);
std::string fieldVtk(int dim, const std::vector<double>& coords,
                     const std::vector<std::pair<std::string, std::vector<double>>>& fields,
                     const std::string& title);

}  // namespace app
}  // namespace frach2
