// Conformance with PyGeM (mathLab/PyGeM, an independent Python FFD): its sphere case, read from
// ../shared/conformance/pygem. PyGeM's conventions (the folder's README) map to our lattice as
//   P0 = box origin, S = Lx·R[:,0], T = Ly·R[:,1], U = Lz·R[:,2], R = Rx(ax)·Ry(ay)·Rz(az),
//   divisions = n control points − 1 (Bezier),
//   P_ijk = o + R·L·(i/l + μx_ijk, j/m + μy_ijk, k/n + μz_ijk),
// outside points unchanged (our "keep").
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "exo/core/ffd.h"
#include "test_util.h"

namespace exo::core {
namespace {

struct PygemParams {
  std::map<std::string, double> scalars;  // "n control points x", "box length y", ...
  std::map<char, std::map<std::array<int, 3>, double>> mu;  // 'x' → (i, j, k) → μ
};

PygemParams ReadPrm(const std::filesystem::path& file) {
  PygemParams p;
  std::ifstream in(file);
  std::string line;
  char param = 0;  // inside a "parameter x|y|z" block
  while (std::getline(in, line)) {
    if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    if (line.find('[') != std::string::npos) continue;
    std::string values = line;
    if (const auto colon = line.find(':'); colon != std::string::npos) {
      std::string key = line.substr(0, colon);
      key.erase(0, key.find_first_not_of(" \t"));
      key.erase(key.find_last_not_of(" \t") + 1);
      values = line.substr(colon + 1);
      param = 0;
      if (key.rfind("parameter ", 0) == 0) {
        param = key.back();
      } else {
        p.scalars[key] = std::stod(values);
        continue;
      }
    }
    if (!param) continue;
    std::istringstream ss(values);
    int i, j, k;
    double v;
    if (ss >> i >> j >> k >> v) p.mu[param][{i, j, k}] = v;
  }
  return p;
}

std::vector<Eigen::Vector3d> ReadXyz(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::vector<Eigen::Vector3d> pts;
  double x, y, z;
  while (in >> x >> y >> z) pts.emplace_back(x, y, z);
  return pts;
}

TEST(FfdPygem, SphereCaseMatchesPygemToFloatPrecision) {
  EXO_NEED_SHARED();
  const auto dir = exo::test::SharedDir() / "conformance" / "pygem";
  const PygemParams prm = ReadPrm(dir / "parameters_test_ffd_sphere.prm");
  const auto orig = ReadXyz(dir / "meshpoints_sphere_orig.xyz");
  const auto expected = ReadXyz(dir / "meshpoints_sphere_mod.xyz");
  ASSERT_EQ(orig.size(), 7200u);
  ASSERT_EQ(expected.size(), orig.size());

  const char* xyz = "xyz";
  Eigen::Vector3d o, len, angle;
  std::array<int, 3> n{};
  for (int a = 0; a < 3; ++a) {
    const std::string c(1, xyz[a]);
    o[a] = prm.scalars.at("box origin " + c);
    len[a] = prm.scalars.at("box length " + c);
    angle[a] = prm.scalars.at("rotation angle " + c) * M_PI / 180.0;
    n[a] = static_cast<int>(prm.scalars.at("n control points " + c));
  }
  EXPECT_EQ(n, (std::array<int, 3>{3, 2, 2}));
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(angle.x(), Eigen::Vector3d::UnitX()) *
                             Eigen::AngleAxisd(angle.y(), Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(angle.z(), Eigen::Vector3d::UnitZ()))
                                .toRotationMatrix();
  // R = Rx·Ry·Rz as the README writes it (Eigen's AngleAxis uses the same right-handed matrices).
  const double cy = std::cos(angle.y()), sy = std::sin(angle.y()), cz = std::cos(angle.z()), sz = std::sin(angle.z());
  Eigen::Matrix3d Ry, Rz;
  Ry << cy, 0, sy, 0, 1, 0, -sy, 0, cy;
  Rz << cz, -sz, 0, sz, cz, 0, 0, 0, 1;
  ASSERT_LT((R - Ry * Rz).cwiseAbs().maxCoeff(), 1e-15);  // angle x is 0 in this case

  FfdLattice L;
  L.basis = FfdBasis::kBezier;
  L.outside = FfdOutside::kKeep;
  L.origin = o.cast<float>();
  const Eigen::Matrix3d axes = R * len.asDiagonal();
  L.axes = axes.cast<float>();
  L.divisions = {n[0] - 1, n[1] - 1, n[2] - 1};
  ASSERT_TRUE(L.IsValid(nullptr));
  std::vector<Vec3f> P(static_cast<std::size_t>(L.ControlPointCount()));
  for (int i = 0; i < n[0]; ++i)
    for (int j = 0; j < n[1]; ++j)
      for (int k = 0; k < n[2]; ++k) {
        Eigen::Vector3d local(static_cast<double>(i) / L.divisions[0], static_cast<double>(j) / L.divisions[1],
                              static_cast<double>(k) / L.divisions[2]);
        for (int a = 0; a < 3; ++a) {
          const auto& m = prm.mu.at(xyz[a]);
          if (auto it = m.find({i, j, k}); it != m.end()) local[a] += it->second;
        }
        P[static_cast<std::size_t>(L.Index(i, j, k))] = (o + axes * local).cast<float>();
      }

  std::vector<Vec3f> in(orig.size()), out(orig.size());
  for (std::size_t v = 0; v < orig.size(); ++v) in[v] = orig[v].cast<float>();
  const FfdBinding b = BindFfd(L, in);
  ASSERT_TRUE((FfdJob{&b, P, out, {}, {}}.Run()));
  int inside = 0, moved = 0;
  double worst = 0.0;
  for (std::size_t v = 0; v < orig.size(); ++v) {
    const Eigen::Vector3d stu = L.LocalFromWorld(orig[v]);
    inside += (stu.array() >= 0.0).all() && (stu.array() <= 1.0).all();
    moved += (expected[v] - orig[v]).norm() > 1e-9;
    const double err = (out[v].cast<double>() - expected[v]).cwiseAbs().maxCoeff();
    worst = std::max(worst, err);
    EXPECT_LT(err, 1e-4) << "point " << v;
    // The double reference reproduces PyGeM far more closely.
    EXPECT_LT((EvaluateFfd(L, P, orig[v]) - expected[v]).cwiseAbs().maxCoeff(), 1e-4) << v;
  }
  EXPECT_EQ(inside, 3932);  // the README's count
  EXPECT_GT(moved, 3000);   // the case really deforms
  RecordProperty("max_abs_error", std::to_string(worst));
}

}  // namespace
}  // namespace exo::core
