// What a bound cage entry exposes to editors (BoundCageOf) and moving its points without binding
// again (SetCageDeformedPoints + DeformStack::Run from the next entry): the same output, bit for
// bit, as parsing and binding the spec with those displacements from scratch.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <string>
#include <utility>
#include <vector>

#include "exo/core/offline/cage_bind.h"
#include "exo/core/offline/cage_deformer.h"
#include "exo/core/offline/deformer.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/obj.h"
#include "exo/core/offline/spec_node.h"
#include "test_util.h"

namespace exo::core {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kCage = test::SourceDir() / "assets" / "arm_cage.obj";
const fs::path kBent = test::SourceDir() / "assets" / "arm_cage_bent.obj";

/// Every 40th vertex of the arm (117 points, no faces): enough to see the map, quick to bind.
Mesh SomeArmPoints() {
  const Mesh arm = ReadObj(test::SourceDir() / "assets" / "arm.obj");
  Mesh m;
  const Eigen::Index n = (arm.vertex_count() + 39) / 40;
  m.positions.resize(n, 3);
  for (Eigen::Index i = 0; i < n; ++i) m.positions.row(i) = arm.positions.row(40 * i);
  return m;
}

DeformStack Parse(const json& entry) {
  return ParseDeformStack(SpecNode(json{{"deformers", json::array({entry})}}, "spec.json"));
}

TEST(CageEdit, BoundCageOfGivesTheCageTheDeformerApplies) {
  const Mesh points = SomeArmPoints();
  SerialRunner runner;
  DeformStack stack = Parse({{"type", "cage"}, {"cage", kCage.string()}, {"deformed", kBent.string()}, {"level", 1}});
  EXPECT_FALSE(BoundCageOf(*stack.deformers[0]));  // not bound yet
  stack.Run(points, runner);
  const std::optional<BoundCage> b = BoundCageOf(*stack.deformers[0]);
  ASSERT_TRUE(b);
  const Mesh rest = ReadObj(kCage), bent = ReadObj(kBent);
  EXPECT_TRUE(b->rest_cage.positions == rest.positions);
  EXPECT_EQ(b->rest_cage.face_vertices, rest.face_vertices);
  ASSERT_EQ(b->deformed_points.size(), 194u);
  for (Eigen::Index k = 0; k < 194; ++k) EXPECT_EQ(b->deformed_points[k], Vec3f(bent.positions.row(k).transpose())) << k;
  EXPECT_FALSE(b->has_displacements);
  EXPECT_EQ(b->deformed_file, kBent);
  EXPECT_EQ(b->level, 1);
  // The refined surfaces Q = S·P and Q' = S·P': one topology, triangles indexing refined points.
  ASSERT_EQ(b->refined_rest.rows(), b->refined_deformed.rows());
  EXPECT_GT(b->refined_rest.rows(), 194);
  EXPECT_FALSE(b->refined_triangles.empty());
  for (const Eigen::Vector3i& t : b->refined_triangles)
    for (int c = 0; c < 3; ++c) ASSERT_LT(t[c], b->refined_rest.rows());
  // The bend leaves the cage below z = 0.5 where it was: refined points far below stay put, and
  // points of the bent top moved.
  double still = 0.0, moved = 0.0;
  for (Eigen::Index r = 0; r < b->refined_rest.rows(); ++r) {
    const double d = (b->refined_deformed.row(r) - b->refined_rest.row(r)).norm();
    if (b->refined_rest(r, 2) < 0.2f) still = std::max(still, d);
    if (b->refined_rest(r, 2) > 1.0f) moved = std::max(moved, d);
  }
  EXPECT_LT(still, 1e-5);
  EXPECT_GT(moved, 0.1);

  // An ffd entry is no cage.
  DeformStack ffd = ParseDeformStack(SpecNode(json::parse(R"({"deformers": [{"type": "ffd", "divisions": [1, 1, 1]}]})"), "spec.json"));
  ffd.Run(points, runner);
  EXPECT_FALSE(BoundCageOf(*ffd.deformers[0]));
  const std::vector<Eigen::Vector3d> zero(194, Eigen::Vector3d::Zero());
  EXPECT_FALSE(SetCageDeformedPoints(*ffd.deformers[0], zero));
}

TEST(CageEdit, SettingThePointsWithoutRebindingMatchesAFreshBindOfThoseDisplacements) {
  const Mesh points = SomeArmPoints();
  SerialRunner runner;
  DeformStack stack = Parse({{"type", "cage"}, {"cage", kCage.string()}, {"deformed", kBent.string()}, {"level", 1}});
  const Mesh bent_out = stack.Run(points, runner);
  // Displacements: the top ring and cap (z = 1.1) up by 0.2, a twist of ring 12.
  std::vector<Eigen::Vector3d> d(194, Eigen::Vector3d::Zero());
  json dj = json::array();
  for (int k = 0; k < 194; ++k) {
    if (k >= 184 && k != 192) d[k] = Eigen::Vector3d(0.0, 0.2, 0.0);
    if (k >= 96 && k < 104) d[k] = Eigen::Vector3d(0.01 * (k - 100), 0.0, 0.03);
    dj.push_back({d[k].x(), d[k].y(), d[k].z()});
  }
  EXPECT_FALSE(SetCageDeformedPoints(*stack.deformers[0], std::span(d).first(193)));  // wrong count: unchanged
  ASSERT_TRUE(SetCageDeformedPoints(*stack.deformers[0], d));
  const Mesh edited = stack.Run(points, runner, nullptr, 1);  // no bind
  const std::optional<BoundCage> b = BoundCageOf(*stack.deformers[0]);
  ASSERT_TRUE(b);
  EXPECT_TRUE(b->has_displacements);

  DeformStack fresh = Parse({{"type", "cage"}, {"cage", kCage.string()}, {"displacements", dj}, {"level", 1}});
  const Mesh expected = fresh.Run(points, runner);
  EXPECT_TRUE(edited.positions == expected.positions);
  EXPECT_FALSE(edited.positions == bent_out.positions);
  const std::optional<BoundCage> f = BoundCageOf(*fresh.deformers[0]);
  ASSERT_TRUE(f);
  EXPECT_EQ(f->deformed_points, b->deformed_points);
  EXPECT_TRUE(f->refined_deformed == b->refined_deformed);
}

// ReadCageTags (what the cage entry and its sidecar go through, and the sidecar's fuzz target):
// the sidecar's own creases are read into the cage; an index past the cage, a pair that is not
// an edge and a negative sharpness are rejected naming the JSON path.
TEST(CageEdit, ReadCageTagsReadsTheSidecarAndRejectsWhatTheCageCannotHold) {
  Cage cage;
  cage.mesh = ReadObj(kCage);
  cage.name = kCage.string();
  const SpecNode side = ReadSpecFile(test::SourceDir() / "assets" / "arm_cage.cage.json");
  ReadCageTags(side, cage);
  ASSERT_EQ(cage.creases.size(), 16u);
  EXPECT_EQ(cage.creases[8].a, 184);
  EXPECT_EQ(cage.creases[8].b, 185);
  EXPECT_EQ(cage.creases[8].sharpness, 10.0f);
  std::string why;
  EXPECT_TRUE(cage.IsValid(&why)) << why;
  const std::int32_t V = cage.mesh.vertex_count();
  for (const auto& [text, message] : std::vector<std::pair<std::string, std::string>>{
           {R"({"corners": [[)" + std::to_string(V) + ", 1]]}", "corners[0][0]: vertex " + std::to_string(V) + " out of range"},
           {R"({"creases": [[0, 2, 1]]})", "creases[0]: (0, 2) is not an edge"},
           {R"({"corners": [[0, -1]]})", "corners[0][1]: sharpness must be >= 0"}}) {
    Cage c;
    c.mesh = cage.mesh;
    c.name = cage.name;
    try {
      ReadCageTags(ParseSpecText(text, "x.cage.json"), c);
      ADD_FAILURE() << text << " accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("x.cage.json"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace exo::core
