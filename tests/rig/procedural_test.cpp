// The procedural tube figure: a closed, outward-facing, well-weighted skin at the size asked for.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <utility>

#include "exo/rig/offline/procedural.h"
#include "exo/rig/scene.h"

namespace exo::rig {
namespace {

TEST(TubeFigure, IsClosedOutwardAndWeightedAtTheSizeAsked) {
  for (std::size_t target : {2000u, 20000u, 200000u}) {
    TubeFigureOptions o;
    o.vertices = target;
    const Scene scene = MakeTubeFigure(o);
    ASSERT_EQ(scene.meshes.size(), 1u);
    const Primitive& p = scene.meshes[0].primitives[0];
    const auto n = static_cast<std::size_t>(p.vertex_count());
    EXPECT_GT(n, target * 8 / 10) << target;
    EXPECT_LT(n, target * 12 / 10) << target;
    // Closed and consistently oriented: every directed edge once, its reverse once.
    std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
    for (std::size_t t = 0; t < p.triangles.size(); t += 3)
      for (int c = 0; c < 3; ++c) ++edges[{p.triangles[t + c], p.triangles[t + (c + 1) % 3]}];
    for (const auto& [e, count] : edges) {
      ASSERT_EQ(count, 1) << "edge " << e.first << "-" << e.second;
      ASSERT_EQ(edges.count({e.second, e.first}), 1u) << "boundary edge " << e.first << "-" << e.second;
    }
    // Outward: the enclosed volume (divergence theorem) is positive and close to the tubes' own.
    double volume = 0;
    for (std::size_t t = 0; t < p.triangles.size(); t += 3) {
      const Eigen::Vector3d a = p.positions.row(p.triangles[t]).cast<double>().transpose(),
                            b = p.positions.row(p.triangles[t + 1]).cast<double>().transpose(),
                            c = p.positions.row(p.triangles[t + 2]).cast<double>().transpose();
      volume += a.dot(b.cross(c)) / 6.0;
    }
    double tubes = 0;  // Σ π L (r0² + r0 r1 + r1²)/3, the truncated cones
    for (const TubeFigureLimb& limb : TubeFigureLimbs()) {
      auto world = [&](const std::string& name) {
        Eigen::Vector3f w = Eigen::Vector3f::Zero();
        for (std::int32_t j = 0; j < static_cast<std::int32_t>(scene.skeleton.names.size()); ++j)
          if (scene.skeleton.names[static_cast<std::size_t>(j)] == name)
            for (std::int32_t k = j; k >= 0; k = scene.skeleton.parents[static_cast<std::size_t>(k)])
              w += scene.skeleton.rest[static_cast<std::size_t>(k)].translation;
        return w;
      };
      const double L = (world(limb.chain.back()) - world(limb.chain.front())).norm();
      const double r0 = limb.radius_root, r1 = limb.radius_end;
      tubes += std::acos(-1.0) * L * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0;
    }
    EXPECT_GT(volume, 0.97 * tubes) << target;
    EXPECT_LT(volume, 1.0 * tubes) << target;  // inscribed polygons: never more
    // Normals agree with the faces around them (area-weighted sum of their normals), except on
    // the rims of the flat end caps, where a vertex keeps its side's smooth normal.
    std::vector<Eigen::Vector3d> face_normal_sum(n, Eigen::Vector3d::Zero());
    std::vector<int> valence(n, 0);
    for (std::size_t t = 0; t < p.triangles.size(); t += 3) {
      const Eigen::Vector3d a = p.positions.row(p.triangles[t]).cast<double>().transpose(),
                            b = p.positions.row(p.triangles[t + 1]).cast<double>().transpose(),
                            c = p.positions.row(p.triangles[t + 2]).cast<double>().transpose();
      for (int k = 0; k < 3; ++k) {
        face_normal_sum[p.triangles[t + k]] += (b - a).cross(c - a);
        ++valence[p.triangles[t + k]];
      }
    }
    std::vector<char> rim(n, 0);  // neighbours of a cap centre (the one vertex of valence ≥ 8)
    for (std::size_t t = 0; t < p.triangles.size(); t += 3)
      for (int k = 0; k < 3; ++k)
        if (valence[p.triangles[t + k]] >= 8)
          for (int m = 0; m < 3; ++m) rim[p.triangles[t + m]] = m != k;
    std::size_t checked = 0;
    for (std::size_t v = 0; v < n; ++v) {
      ASSERT_NEAR(p.normals.row(static_cast<Eigen::Index>(v)).norm(), 1.0f, 1e-5f);
      if (rim[v]) continue;
      ++checked;
      const Eigen::Vector3d nv = p.normals.row(static_cast<Eigen::Index>(v)).cast<double>().transpose();
      ASSERT_GT(face_normal_sum[v].normalized().dot(nv), 0.9) << v;
    }
    EXPECT_GT(checked, n * 8 / 10);
    // Weights: four slots, non-negative, summing to 1, on joints of the skin.
    ASSERT_EQ(p.influences, 4);
    for (std::size_t v = 0; v < n; ++v) {
      float sum = 0;
      for (int k = 0; k < 4; ++k) {
        const float w = p.weights[4 * v + static_cast<std::size_t>(k)];
        ASSERT_GE(w, 0.0f);
        sum += w;
        ASSERT_LT(p.joints[4 * v + static_cast<std::size_t>(k)], scene.skins[0].joints.size());
      }
      ASSERT_NEAR(sum, 1.0f, 1e-6f) << v;
    }
  }
}

TEST(TubeFigure, BindPoseSkinsToTheRestMeshAndWeightsAreContinuousAlongLimbs) {
  const Scene scene = MakeTubeFigure({});
  ScenePose pose;
  pose.Resize(scene);
  EvaluatePose(scene, nullptr, 0.0f, pose);
  core::SerialRunner serial;
  core::Points3f posed, normals;
  DeformPrimitive(scene, pose, 0, 0, SkinningMethod::kLinear, posed, &normals, serial);
  const Primitive& p = scene.meshes[0].primitives[0];
  EXPECT_LT((posed - p.positions).cwiseAbs().maxCoeff(), 1e-6f);
  // Weights are Lipschitz along the limbs: across any edge they change by at most the edge's
  // length over the shortest ramp (2·min(blend·r, 0.45·bone) over the interior joints): no jump.
  std::map<std::string, Eigen::Vector3f> world;
  for (std::size_t j = 0; j < scene.skeleton.names.size(); ++j) {
    const std::int32_t parent = scene.skeleton.parents[j];
    world[scene.skeleton.names[j]] = scene.skeleton.rest[j].translation +
        (parent < 0 ? Eigen::Vector3f::Zero() : world[scene.skeleton.names[static_cast<std::size_t>(parent)]]);
  }
  double ramp = 1e30;
  for (const TubeFigureLimb& limb : TubeFigureLimbs()) {
    const double length = (world[limb.chain.back()] - world[limb.chain.front()]).norm();
    for (std::size_t k = 1; k + 1 < limb.chain.size(); ++k) {
      const double x = (world[limb.chain[k]] - world[limb.chain.front()]).norm();
      const double r = limb.radius_root + (limb.radius_end - limb.radius_root) * x / length;
      const double bones = std::min((world[limb.chain[k]] - world[limb.chain[k - 1]]).norm(),
                                    (world[limb.chain[k + 1]] - world[limb.chain[k]]).norm());
      ramp = std::min(ramp, 2 * std::min(TubeFigureOptions{}.blend * r, 0.45 * bones));
    }
  }
  double worst = 0;  // the largest |Δw| / (|Δp| / ramp): at most 1
  for (std::size_t t = 0; t < p.triangles.size(); t += 3)
    for (int c = 0; c < 3; ++c) {
      const std::uint32_t a = p.triangles[t + c], b = p.triangles[t + (c + 1) % 3];
      std::map<std::uint16_t, float> wa, wb;
      for (int k = 0; k < 4; ++k) {
        wa[p.joints[4 * a + k]] += p.weights[4 * a + k];
        wb[p.joints[4 * b + k]] += p.weights[4 * b + k];
      }
      float jump = 0;
      for (const auto& [j, w] : wa) jump = std::max(jump, std::abs(w - (wb.count(j) ? wb[j] : 0.0f)));
      for (const auto& [j, w] : wb) jump = std::max(jump, std::abs(w - (wa.count(j) ? wa[j] : 0.0f)));
      const double step = (p.positions.row(a) - p.positions.row(b)).norm();
      worst = std::max(worst, jump / (step / ramp) - 1e-4 / step);
    }
  EXPECT_LE(worst, 1.0);
  EXPECT_GT(worst, 0.5);  // and the ramps are there: some edge crosses one at nearly its slope
}

}  // namespace
}  // namespace exo::rig
