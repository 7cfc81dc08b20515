#include "FracH2_Output.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace frach2 {
namespace app {
namespace {
std::string encodeNumber(double v) {
  if (!std::isfinite(v)) return "null";  // JSON has no NaN/Inf
  std::ostringstream o;
  o << std::setprecision(17) << v;
  return o.str();
}
std::string encodeString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          out += buf;
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}
}  // namespace

JsonObject& JsonObject::set(const std::string& key, double v) {
  for (auto& kv : scalars_) if (kv.first == key) { kv.second = encodeNumber(v); return *this; }
  scalars_.emplace_back(key, encodeNumber(v));
  order_.emplace_back(false, scalars_.size() - 1);
  return *this;
}
JsonObject& JsonObject::set(const std::string& key, long long v) {
  for (auto& kv : scalars_) if (kv.first == key) { kv.second = std::to_string(v); return *this; }
  scalars_.emplace_back(key, std::to_string(v));
  order_.emplace_back(false, scalars_.size() - 1);
  return *this;
}
JsonObject& JsonObject::set(const std::string& key, bool v) {
  for (auto& kv : scalars_) if (kv.first == key) { kv.second = v ? "true" : "false"; return *this; }
  scalars_.emplace_back(key, v ? "true" : "false");
  order_.emplace_back(false, scalars_.size() - 1);
  return *this;
}
JsonObject& JsonObject::set(const std::string& key, const std::string& v) {
  for (auto& kv : scalars_) if (kv.first == key) { kv.second = encodeString(v); return *this; }
  scalars_.emplace_back(key, encodeString(v));
  order_.emplace_back(false, scalars_.size() - 1);
  return *this;
}
JsonObject& JsonObject::object(const std::string& key) {
  for (auto& kv : objects_) if (kv.first == key) return kv.second;
  objects_.emplace_back(key, JsonObject());
  order_.emplace_back(true, objects_.size() - 1);
  return objects_.back().second;
}
std::string JsonObject::str(int indent) const {
  const std::string pad(indent + 2, ' ');
  std::ostringstream o;
  o << "{";
  for (std::size_t i = 0; i < order_.size(); ++i) {
    o << (i ? ",\n" : "\n") << pad;
    if (order_[i].first) {
      const auto& kv = objects_[order_[i].second];
      o << encodeString(kv.first) << ": " << kv.second.str(indent + 2);
    } else {
      const auto& kv = scalars_[order_[i].second];
      o << encodeString(kv.first) << ": " << kv.second;
    }
  }
  o << "\n" << std::string(indent, ' ') << "}";
  return o.str();
}

std::string JsonObject::encoded(const std::string& key) const {
  const auto slash = key.find('/');
  if (slash != std::string::npos) {
    const std::string head = key.substr(0, slash);
    for (const auto& kv : objects_)
      if (kv.first == head) return kv.second.encoded(key.substr(slash + 1));
  } else {
    for (const auto& kv : scalars_)
      if (kv.first == key) return kv.second;
  }
  throw std::out_of_range("summary has no entry \"" + key + "\"");
}

double JsonObject::number(const std::string& key) const {
  const std::string v = encoded(key);
  if (v == "true") return 1;
  if (v == "false") return 0;
  if (v == "null") return std::numeric_limits<double>::quiet_NaN();
  return std::stod(v);
}

void writeFileAtomically(const std::string& path, const std::string& content) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw std::runtime_error(path + ": cannot open for writing");
    out << content;
    out.flush();
    if (!out) {
      std::remove(tmp.c_str());
      throw std::runtime_error(path + ": write failed");
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw std::runtime_error(path + ": cannot rename the temporary file into place");
  }
}

std::string profileCsv(int dim, const std::vector<double>& coords, const std::vector<double>& u, double h,
                       const std::function<double(const double*)>& exact) {
  // Points on the line y = 0 (and z = 0): within half a spacing of it, sorted by x.
  const std::size_t n = u.size();
  std::vector<std::pair<double, std::size_t>> rows;  // (x, point)
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < n; ++i) {
    double off = 0;
    for (int k = 1; k < dim; ++k) off = std::max(off, std::abs(coords[i * dim + k]));
    best = std::min(best, off);
  }
  for (std::size_t i = 0; i < n; ++i) {
    double off = 0;
    for (int k = 1; k < dim; ++k) off = std::max(off, std::abs(coords[i * dim + k]));
    if (off <= best + 0.25 * h) rows.emplace_back(coords[i * dim], i);
  }
  std::sort(rows.begin(), rows.end());
  std::ostringstream o;
  o << (exact ? "x,u,exact\n" : "x,u\n") << std::setprecision(17);
  for (const auto& r : rows) {
    o << r.first << "," << u[r.second];
    if (exact) o << "," << exact(&coords[r.second * dim]);
    o << "\n";
  }
  return o.str();
}

std::string fieldVtk(int dim, const std::vector<double>& coords,
                     const std::vector<std::pair<std::string, std::vector<double>>>& fields,
                     const std::string& title) {
  const std::size_t n = coords.size() / dim;
  std::ostringstream o;
  o << "# vtk DataFile Version 3.0\n" << title.substr(0, 250) << "\nASCII\nDATASET POLYDATA\n";
  o << "POINTS " << n << " double\n" << std::setprecision(17);
  for (std::size_t i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) o << (k ? " " : "") << (k < dim ? coords[i * dim + k] : 0.0);
    o << "\n";
  }
  o << "VERTICES " << n << " " << 2 * n << "\n";
  for (std::size_t i = 0; i < n; ++i) o << "1 " << i << "\n";
  o << "POINT_DATA " << n << "\n";
  for (const auto& f : fields) {
    o << "SCALARS " << f.first << " double 1\nLOOKUP_TABLE default\n";
    for (double v : f.second) o << v << "\n";
  }
  return o.str();
}

}  // namespace app
}  // namespace frach2
