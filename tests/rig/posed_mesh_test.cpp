// rig::LayOutPosedMesh / rig::PoseMesh: every primitive of every instance laid out once as one
// mesh (parts, materials, texture coordinates), posed again into the same buffers — the bits of
// DeformPrimitive for each part and of rig::PosedMesh for the whole.
#include <gtest/gtest.h>

#include <cstring>
#include <numbers>

#include "alloc_counter.h"
#include "exo/rig/offline/gltf.h"
#include "rig/rig_test_util.h"

namespace exo::rig {
namespace {

bool SameBits(const core::Points3f& a, const core::Points3f& b) {
  return a.rows() == b.rows() && std::memcmp(a.data(), b.data(), sizeof(float) * static_cast<std::size_t>(a.size())) == 0;
}

/// The tube arm (skinned, no texture coordinates, no material) with a second primitive: an
/// unskinned textured triangle of material 3 that follows the shoulder node.
Scene TwoPartScene() {
  Scene scene = test::MakeTubeArmScene();
  Primitive tri;
  tri.positions.resize(3, 3);
  tri.positions << 0, 1, 0, 1, 1, 0, 0, 1, 1;
  tri.normals.resize(3, 3);
  tri.normals << 1, 0, 0, 1, 0, 0, 1, 0, 0;
  tri.texcoords.resize(3, 2);
  tri.texcoords << 0.25f, 0.5f, 0.75f, 0.5f, 0.25f, 1.0f;
  tri.triangles = {0, 1, 2};
  tri.material = 3;
  scene.meshes[0].primitives.push_back(std::move(tri));
  return scene;
}

ScenePose BentPose(const Scene& scene) {
  ScenePose pose;
  pose.Resize(scene);
  pose.SetRest(scene);
  pose.locals[0].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(0.3f, Eigen::Vector3f::UnitY()));
  pose.locals[1].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(1.1f, Eigen::Vector3f::UnitZ()));
  UpdatePose(scene, pose);
  return pose;
}

TEST(PosedMeshLayout, PartsFollowOneAnotherWithTheirMaterialsAndTexcoords) {
  const Scene scene = TwoPartScene();
  const PosedMeshLayout layout = LayOutPosedMesh(scene);
  const Primitive& arm = scene.meshes[0].primitives[0];
  ASSERT_EQ(layout.parts.size(), 2u);
  EXPECT_EQ(layout.parts[0].first_vertex, 0);
  EXPECT_EQ(layout.parts[0].vertex_count, arm.vertex_count());
  EXPECT_EQ(layout.parts[0].first_face, 0);
  EXPECT_EQ(layout.parts[0].face_count, arm.triangle_count());
  EXPECT_EQ(layout.parts[0].material, -1);
  EXPECT_EQ(layout.parts[1].instance, 0);
  EXPECT_EQ(layout.parts[1].primitive, 1);
  EXPECT_EQ(layout.parts[1].first_vertex, arm.vertex_count());
  EXPECT_EQ(layout.parts[1].vertex_count, 3);
  EXPECT_EQ(layout.parts[1].first_face, arm.triangle_count());
  EXPECT_EQ(layout.parts[1].face_count, 1);
  EXPECT_EQ(layout.first_material(), 3);
  ASSERT_EQ(layout.mesh.vertex_count(), arm.vertex_count() + 3);
  ASSERT_EQ(layout.mesh.face_count(), arm.triangle_count() + 1);
  EXPECT_TRUE(layout.mesh.has_normals());
  const auto last = layout.mesh.face(layout.mesh.face_count() - 1);
  EXPECT_EQ(std::vector<std::int32_t>(last.begin(), last.end()),
            (std::vector<std::int32_t>{arm.vertex_count(), arm.vertex_count() + 1, arm.vertex_count() + 2}));
  const core::ObjMesh obj = SceneObjMesh(scene, layout.mesh);  // the OBJ groups of the parts
  ASSERT_EQ(obj.groups.size(), 2u);
  EXPECT_EQ(obj.groups[1].name, "arm_p1");
  EXPECT_EQ(obj.groups[1].first_face, arm.triangle_count());
  // Texture coordinates: the triangle's, zeros for the arm that has none.
  ASSERT_EQ(layout.texcoords.rows(), layout.mesh.vertex_count());
  EXPECT_TRUE(layout.texcoords.topRows(arm.vertex_count()).isZero(0.0f));
  EXPECT_EQ(layout.texcoords.row(arm.vertex_count() + 2), Eigen::RowVector2f(0.25f, 1.0f));
  // Without any, no texture coordinates at all.
  EXPECT_EQ(LayOutPosedMesh(test::MakeTubeArmScene()).texcoords.rows(), 0);
}

TEST(PosedMeshLayout, PoseMeshHasTheBitsOfDeformPrimitiveAndPosedMesh) {
  const Scene scene = TwoPartScene();
  core::SerialRunner serial;
  PosedMeshLayout layout = LayOutPosedMesh(scene);
  for (SkinningMethod method : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
    const ScenePose pose = BentPose(scene);
    layout.mesh.positions.setConstant(-7.0f);  // nothing left from the last pose
    layout.mesh.normals.setConstant(-7.0f);
    PoseMesh(scene, pose, method, serial, layout);
    for (const PosedMeshPart& part : layout.parts) {
      core::Points3f p, n;
      DeformPrimitive(scene, pose, part.instance, part.primitive, method, p, &n, serial);
      EXPECT_TRUE(SameBits(layout.mesh.positions.middleRows(part.first_vertex, part.vertex_count), p)) << part.primitive;
      EXPECT_TRUE(SameBits(layout.mesh.normals.middleRows(part.first_vertex, part.vertex_count), n)) << part.primitive;
    }
    const core::Mesh whole = PosedMesh(scene, pose, method, serial);
    EXPECT_TRUE(SameBits(layout.mesh.positions, whole.positions));
    EXPECT_TRUE(SameBits(layout.mesh.normals, whole.normals));
    EXPECT_EQ(layout.mesh.face_vertices, whole.face_vertices);
    // The bent arm moved; the triangle follows the shoulder's rotation.
    EXPECT_NE(layout.mesh.positions.row(layout.parts[1].first_vertex + 1), scene.meshes[0].primitives[1].positions.row(1));
  }
}

TEST(PosedMeshLayout, PosingAgainAllocatesNothing) {
  const Scene scene = TwoPartScene();
  core::SerialRunner serial;
  PosedMeshLayout layout = LayOutPosedMesh(scene);
  const ScenePose pose = BentPose(scene);
  PoseMesh(scene, pose, SkinningMethod::kLinear, serial, layout);
  exo::test::AllocationCounter counter;
  PoseMesh(scene, pose, SkinningMethod::kDualQuaternion, serial, layout);
  EXPECT_EQ(counter.allocations(), 0u);
}

}  // namespace
}  // namespace exo::rig
