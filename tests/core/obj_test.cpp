#include "exo/core/offline/obj.h"

#include <gtest/gtest.h>

#include <random>
#include <sstream>

#include "exo/core/offline/error.h"
#include "test_util.h"

namespace exo::core {
namespace {

std::string Write(const ObjMesh& m) {
  std::ostringstream ss;
  WriteObj(m, ss);
  return ss.str();
}

TEST(Obj, ParsesAllFaceFormsAndNegativeIndices) {
  const std::string text =
      "# comment\n"
      "mtllib skin.mtl\n"
      "o body\n"
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0\n"
      "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
      "vn 0 0 1\n"
      "g front\n"
      "usemtl red\n"
      "f 1 2 3\n"
      "f 1/1 3/3 4/4\n"
      "f 1//1 2//1 3//1\r\n"
      "f -4/-4/-1 -3/-3/-1 -2/-2/-1 -1/-1/-1\n"
      "s off\n";
  const ObjMesh m = ParseObj(text, "t.obj");
  ASSERT_EQ(m.vertex_count(), 4);
  ASSERT_EQ(m.face_count(), 4);
  EXPECT_EQ(m.face(3).size(), 4u);
  EXPECT_EQ(m.face(3)[0], 0);
  EXPECT_EQ(m.face(3)[3], 3);
  ASSERT_EQ(m.face_texcoords.size(), m.face_vertices.size());
  EXPECT_EQ(m.face_texcoords[0], -1);  // first face has no vt
  EXPECT_EQ(m.face_texcoords[4], 2);   // 3/3
  ASSERT_TRUE(m.has_normals());
  EXPECT_FLOAT_EQ(m.normals(0, 2), 1.0f);
  ASSERT_EQ(m.groups.size(), 5u);  // mtllib, o, g, usemtl, s
  EXPECT_EQ(m.groups[1].name, "body");
  EXPECT_EQ(m.groups[2].name, "front");
  EXPECT_EQ(m.groups[4].first_face, 4);
  EXPECT_EQ(m.groups[4].kind, 's');
}

TEST(Obj, RoundTripIsExactAndKeepsOrderAndNames) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1e4f, 1e4f);
  ObjMesh m;
  m.positions.resize(500, 3);
  for (int i = 0; i < 500; ++i)
    for (int d = 0; d < 3; ++d) m.positions(i, d) = u(rng) * std::pow(10.0f, static_cast<float>(i % 7) - 3);
  m.positions(0, 0) = 1.0f / 3.0f;
  m.positions(1, 1) = std::nextafter(1.0f, 2.0f);
  m.positions(2, 2) = -0.0f;
  m.positions(3, 0) = 1e-38f;
  m.groups.push_back({'o', "thing", 0});
  m.groups.push_back({'g', "half two", 50});
  for (int f = 0; f < 100; ++f) {
    const std::int32_t q[4] = {f, f + 1, f + 2, f + 3};
    m.AddFace(q);
  }
  RecomputeNormals(m);
  const std::string text = Write(m);
  const ObjMesh r = ParseObj(text, "r.obj");
  ASSERT_EQ(r.vertex_count(), m.vertex_count());
  for (int i = 0; i < 500; ++i)
    for (int d = 0; d < 3; ++d) ASSERT_EQ(r.positions(i, d), m.positions(i, d)) << i << "," << d;
  EXPECT_EQ(r.face_vertices, m.face_vertices);
  EXPECT_EQ(r.face_offsets, m.face_offsets);
  ASSERT_EQ(r.groups.size(), 2u);
  EXPECT_EQ(r.groups[1].name, "half two");
  EXPECT_EQ(r.groups[1].first_face, 50);
  EXPECT_EQ(Write(r), text);  // a second round trip is byte-identical
}

TEST(Obj, TexcoordsPassThrough) {
  const std::string text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.25 0.5\nvt 1 0\nvt 0 1\nf 1/3 2/1 3/2\n";
  const ObjMesh m = ParseObj(text, "t.obj");
  const ObjMesh r = ParseObj(Write(m), "r.obj");
  ASSERT_EQ(r.texcoords.rows(), 3);
  EXPECT_EQ(r.texcoords(0, 0), 0.25f);
  EXPECT_EQ(r.face_texcoords, (std::vector<std::int32_t>{2, 0, 1}));
}

void ExpectError(const std::string& text, const std::string& expected) {
  try {
    ParseObj(text, "mesh.obj");
    FAIL() << "no error for: " << text;
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
  }
}

TEST(Obj, BadInputNamesFileAndLine) {
  ExpectError("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 40\n", "mesh.obj:4: face index 40 out of range (3 vertices)");
  ExpectError("v 0 0\n", "mesh.obj:1: expected a coordinate");
  ExpectError("v 0 0 abc\n", "mesh.obj:1: expected a coordinate, got 'abc'");
  ExpectError("v 0 0 0\nv 1 0 0\nf 1 2\n", "mesh.obj:3: face has 2 corners");
  ExpectError("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "mesh.obj:4: face index 0 out of range");
  ExpectError("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/2 2 3\n", "mesh.obj:4: texture coordinate index 2 out of range");
  ExpectError("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1//1 2 3\n", "mesh.obj:4: normal index 1 out of range");
  ExpectError("v 1e999 0 0\n", "mesh.obj:1: number '1e999' out of range");
  ExpectError("v nan 0 0\n", "mesh.obj:1:");
  ExpectError("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/x 2 3\n", "mesh.obj:4: bad texture coordinate index 'x'");
}

TEST(Obj, NormalsAreAreaWeighted) {
  // Two triangles of different areas at a right angle share vertex 0: its normal leans to the
  // larger one by the ratio of areas.
  Mesh m;
  m.positions.resize(5, 3);
  m.positions << 0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0, 1, 0, 1, 0;
  const std::int32_t a[3] = {0, 1, 2};  // area 2, normal +z
  const std::int32_t b[3] = {0, 3, 4};  // area 0.5, normal +x (0,0,1)x(0,1,0) = (-1,0,0)
  m.AddFace(a);
  m.AddFace(b);
  RecomputeNormals(m);
  const Eigen::Vector3f expected = Eigen::Vector3f(-0.5f, 0, 2).normalized();
  EXPECT_NEAR((m.normals.row(0).transpose() - expected).norm(), 0.0f, 1e-6f);
  EXPECT_NEAR((m.normals.row(1).transpose() - Eigen::Vector3f(0, 0, 1)).norm(), 0.0f, 1e-6f);
}

}  // namespace
}  // namespace exo::core
