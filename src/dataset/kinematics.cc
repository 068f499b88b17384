#include "dataset/kinematics.h"

#include <algorithm>
#include <cctype>
#include <cmath>

namespace demian::dataset {

namespace {

using Vec3 = std::array<double, 3>;
using json = nlohmann::json;

constexpr double kPi = 3.14159265358979323846;
constexpr size_t kMaxJoints = 32;

Status Bad(const std::string& file, const std::string& key, const std::string& what) {
  return Status::Corrupt(file + ": key 'kinematics." + key + "': " + what);
}

Result<double> Number(const json& obj, const char* key, const std::string& file, const std::string& path,
                      double fallback) {
  auto it = obj.find(key);
  if (it == obj.end()) return fallback;
  if (!it->is_number() || !std::isfinite(it->get<double>())) return Bad(file, path, "expected a finite number");
  return it->get<double>();
}

Result<std::vector<double>> Numbers(const json& v, const std::string& file, const std::string& path, size_t want) {
  if (!v.is_array() || (want && v.size() != want))
    return Bad(file, path, "expected a list of " + std::to_string(want) + " numbers");
  std::vector<double> out;
  for (const auto& e : v) {
    if (!e.is_number() || !std::isfinite(e.get<double>())) return Bad(file, path, "expected finite numbers");
    out.push_back(e.get<double>());
  }
  return out;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// 3x4 rigid transform applied to points.
struct Rigid {
  double r[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  Vec3 t{0, 0, 0};
  Vec3 Apply(const Vec3& p) const {
    Vec3 out;
    for (int i = 0; i < 3; ++i) out[i] = r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2] + t[i];
    return out;
  }
  Rigid Then(const Rigid& b) const {  // this * b
    Rigid c;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) c.r[i][j] = r[i][0] * b.r[0][j] + r[i][1] * b.r[1][j] + r[i][2] * b.r[2][j];
      c.t[i] = r[i][0] * b.t[0] + r[i][1] * b.t[1] + r[i][2] * b.t[2] + t[i];
    }
    return c;
  }
};

// RotX(alpha) TransX(a) RotZ(theta) TransZ(d).
Rigid ModifiedDh(double a, double alpha, double theta, double d) {
  const double ca = std::cos(alpha), sa = std::sin(alpha), ct = std::cos(theta), st = std::sin(theta);
  Rigid m;
  m.r[0][0] = ct, m.r[0][1] = -st, m.r[0][2] = 0;
  m.r[1][0] = st * ca, m.r[1][1] = ct * ca, m.r[1][2] = -sa;
  m.r[2][0] = st * sa, m.r[2][1] = ct * sa, m.r[2][2] = ca;
  m.t = {a, -sa * d, ca * d};
  return m;
}

// exp([S] theta) for a screw S = (w, v): Rodrigues for the rotation, and
// (I theta + (1 - cos) [w] + (theta - sin) [w]^2) v for the translation (|w| = 1), or v theta for
// a pure translation (w = 0).
Rigid ScrewExp(const std::array<double, 6>& s, double theta) {
  Rigid m;
  const double w[3] = {s[0], s[1], s[2]}, v[3] = {s[3], s[4], s[5]};
  const double norm = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
  if (norm < 1e-12) {
    m.t = {v[0] * theta, v[1] * theta, v[2] * theta};
    return m;
  }
  const double k[3][3] = {{0, -w[2], w[1]}, {w[2], 0, -w[0]}, {-w[1], w[0], 0}};
  double k2[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) k2[i][j] = k[i][0] * k[0][j] + k[i][1] * k[1][j] + k[i][2] * k[2][j];
  const double c = std::cos(theta), sn = std::sin(theta);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      double g = (i == j ? theta : 0) + (1 - c) * k[i][j] + (theta - sn) * k2[i][j];
      m.r[i][j] = (i == j ? 1 : 0) + sn * k[i][j] + (1 - c) * k2[i][j];
      m.t[i] += g * v[j];
    }
  }
  return m;
}

}  // namespace

Result<KinematicChain> ParseKinematicChain(const json& j, const std::string& file) {
  if (!j.is_object()) return Bad(file, "", "expected an object");
  KinematicChain c;
  auto model = j.find("model");
  if (model == j.end() || !model->is_string()) return Bad(file, "model", "expected \"dh_modified\" or \"poe\"");
  if (*model == "dh_modified") c.model = KinematicChain::Model::kModifiedDh;
  else if (*model == "poe") c.model = KinematicChain::Model::kProductOfExponentials;
  else return Bad(file, "model", "expected \"dh_modified\" or \"poe\"");

  auto idx = j.find("indices");
  if (idx == j.end() || !idx->is_array() || idx->empty() || idx->size() > kMaxJoints)
    return Bad(file, "indices", "expected a list of 1 to " + std::to_string(kMaxJoints) + " state indices");
  for (const auto& e : *idx) {
    if (!e.is_number_integer() || e.get<int64_t>() < 0 || e.get<int64_t>() > 1'000'000)
      return Bad(file, "indices", "expected non-negative integers");
    c.indices.push_back(static_cast<int>(e.get<int64_t>()));
  }
  const size_t n = c.indices.size();
  c.signs.assign(n, 1.0);
  if (auto s = j.find("signs"); s != j.end()) {
    DEMIAN_ASSIGN_OR_RETURN(c.signs, Numbers(*s, file, "signs", n));
    for (double v : c.signs)
      if (v != 1.0 && v != -1.0) return Bad(file, "signs", "expected 1 or -1 per joint");
  }
  if (auto u = j.find("units"); u != j.end()) {
    if (!u->is_string() || (*u != "radians" && *u != "degrees")) return Bad(file, "units", "expected \"radians\" or \"degrees\"");
    c.degrees = *u == "degrees";
  }
  if (auto l = j.find("length_unit"); l != j.end()) {
    if (!l->is_string() || (*l != "m" && *l != "mm")) return Bad(file, "length_unit", "expected \"m\" or \"mm\"");
    c.length_scale = *l == "mm" ? 1e-3 : 1.0;
  }
  DEMIAN_ASSIGN_OR_RETURN(c.min_displacement, Number(j, "min_displacement", file, "min_displacement", 0.01));
  if (c.min_displacement < 0) return Bad(file, "min_displacement", "must not be negative");
  if (auto nc = j.find("names_contain"); nc != j.end()) {
    if (!nc->is_string()) return Bad(file, "names_contain", "expected a string");
    c.names_contain = nc->get<std::string>();
  }

  if (c.model == KinematicChain::Model::kModifiedDh) {
    auto rows = j.find("rows");
    if (rows == j.end() || !rows->is_array() || rows->size() != n)
      return Bad(file, "rows", "expected one {a, alpha, d, offset} row per index (" + std::to_string(n) + ")");
    for (size_t i = 0; i < n; ++i) {
      const json& r = (*rows)[i];
      const std::string path = "rows[" + std::to_string(i) + "]";
      if (!r.is_object()) return Bad(file, path, "expected an object");
      KinematicChain::DhRow row;
      DEMIAN_ASSIGN_OR_RETURN(row.a, Number(r, "a", file, path + ".a", 0));
      DEMIAN_ASSIGN_OR_RETURN(row.alpha, Number(r, "alpha", file, path + ".alpha", 0));
      DEMIAN_ASSIGN_OR_RETURN(row.d, Number(r, "d", file, path + ".d", 0));
      DEMIAN_ASSIGN_OR_RETURN(row.offset, Number(r, "offset", file, path + ".offset", 0));
      c.rows.push_back(row);
    }
    if (auto t = j.find("tool"); t != j.end()) {
      DEMIAN_ASSIGN_OR_RETURN(auto v, Numbers(*t, file, "tool", 3));
      c.tool = {v[0], v[1], v[2]};
    }
  } else {
    auto screws = j.find("screws");
    if (screws == j.end() || !screws->is_array() || screws->size() != n)
      return Bad(file, "screws", "expected one [wx, wy, wz, vx, vy, vz] screw per index (" + std::to_string(n) + ")");
    for (size_t i = 0; i < n; ++i) {
      DEMIAN_ASSIGN_OR_RETURN(auto v, Numbers((*screws)[i], file, "screws[" + std::to_string(i) + "]", 6));
      const double norm = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
      if (norm > 1e-12 && std::abs(norm - 1) > 1e-6)
        return Bad(file, "screws[" + std::to_string(i) + "]", "the rotation axis must be a unit vector (or zero)");
      c.screws.push_back({v[0], v[1], v[2], v[3], v[4], v[5]});
    }
    auto home = j.find("home");
    if (home == j.end()) return Bad(file, "home", "missing (the end-effector position at zero)");
    DEMIAN_ASSIGN_OR_RETURN(auto v, Numbers(*home, file, "home", 3));
    c.home = {v[0], v[1], v[2]};
  }
  return c;
}

std::array<double, 3> ForwardPosition(const KinematicChain& c, const double* state) {
  const double to_rad = c.degrees ? kPi / 180.0 : 1.0;
  auto theta = [&](size_t i) { return c.signs[i] * state[c.indices[i]] * to_rad; };
  Vec3 p;
  if (c.model == KinematicChain::Model::kModifiedDh) {
    Rigid t;
    for (size_t i = 0; i < c.rows.size(); ++i) {
      const auto& r = c.rows[i];
      t = t.Then(ModifiedDh(r.a, r.alpha, theta(i) + r.offset, r.d));
    }
    p = t.Apply(c.tool);
  } else {
    p = c.home;
    for (size_t i = c.screws.size(); i-- > 0;) p = ScrewExp(c.screws[i], theta(i)).Apply(p);
  }
  for (double& v : p) v *= c.length_scale;
  return p;
}

std::string ChainMismatch(const KinematicChain& c, int state_dim, const std::vector<std::string>& names) {
  const int need = *std::max_element(c.indices.begin(), c.indices.end()) + 1;
  if (state_dim > 0 && state_dim < need)
    return "the state has " + std::to_string(state_dim) + " values, the chain reads index " + std::to_string(need - 1);
  if (!c.names_contain.empty() && !names.empty()) {
    const std::string want = Lower(c.names_contain);
    for (int i : c.indices) {
      if (static_cast<size_t>(i) >= names.size()) continue;
      if (Lower(names[static_cast<size_t>(i)]).find(want) == std::string::npos)
        return "state value " + std::to_string(i) + " is named '" + names[static_cast<size_t>(i)] +
               "', not a joint (no '" + c.names_contain + "')";
    }
  }
  return "";
}

}  // namespace demian::dataset
