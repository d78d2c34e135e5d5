// The compiled rig (exo/rig/rig_asset.h, docs/asset.md): every table round-trips field by field;
// truncated, bit-flipped and hand-crafted hostile files are rejected with a reason and never read
// out of bounds (the suite runs under ASan in CI); a version mismatch names both versions.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <numbers>
#include <set>

#include "exo/core/parallel.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/rig_asset_write.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/offline/rig_file.h"
#include "exo/rig/rig_asset.h"
#include "alloc_counter.h"
#include "rig/rig_test_util.h"
#include "test_util.h"

namespace exo::rig {
namespace {

using core::Vec3f;
using test::MakeTubeArmScene;
using test::TubeArm;
using test::TubeJointLattice;

// ---- field-by-field equality (bit for bit)

template <class T>
void ExpectSameVector(std::span<const T> a, std::span<const T> b, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  if (!a.empty()) {
    EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(T)), 0) << what;
  }
}
template <class T>
void ExpectSameValue(const T& a, const T& b, const std::string& what) {
  EXPECT_EQ(std::memcmp(&a, &b, sizeof(T)), 0) << what;
}
template <class T>
void ExpectSameVector(const core::Table<T>& a, const core::Table<T>& b, const std::string& what) {
  ExpectSameVector(std::span<const T>(a), std::span<const T>(b), what);
}
#define SAME_V(field) ExpectSameVector(a.field, b.field, at + #field)
#define SAME(field) ExpectSameValue(a.field, b.field, at + #field)

void ExpectSameFfd(const core::FfdBinding& a, const core::FfdBinding& b, const std::string& at) {
  SAME(lattice.origin);
  SAME(lattice.axes);
  SAME(lattice.divisions);
  SAME(lattice.basis);
  SAME(lattice.degree);
  SAME(lattice.outside);
  SAME(lattice.falloff);
  SAME_V(s);
  SAME_V(t);
  SAME_V(u);
  SAME_V(cell);
  SAME_V(order);
  SAME_V(basis[0]);
  SAME_V(basis[1]);
  SAME_V(basis[2]);
  SAME(output_count);  // (scratch is re-binding's bucket space, not part of the table)
}

void ExpectSameAsset(const RigAsset& x, const RigAsset& y) {
  {
    const Rig &a = x.rig, &b = y.rig;
    std::string at = "rig.";
    EXPECT_EQ(a.skeleton.names, b.skeleton.names);
    SAME_V(skeleton.parents);
    ASSERT_EQ(a.skeleton.rest.size(), b.skeleton.rest.size());
    for (std::size_t j = 0; j < a.skeleton.rest.size(); ++j) {
      SAME(skeleton.rest[j].translation);
      SAME(skeleton.rest[j].rotation.coeffs());
      SAME(skeleton.rest[j].scale);
    }
    SAME_V(rest_world_from_joint);
    SAME_V(rest_joint_from_world);
    SAME(vertex_count);
    SAME_V(rest_positions);
    SAME_V(rest_normals);
    SAME_V(triangles);
    ASSERT_EQ(a.primitives.size(), b.primitives.size());
    for (std::size_t i = 0; i < a.primitives.size(); ++i) {
      EXPECT_EQ(a.primitives[i].name, b.primitives[i].name);
      SAME(primitives[i].instance);
      SAME(primitives[i].primitive);
      SAME(primitives[i].first_vertex);
      SAME(primitives[i].vertex_count);
      SAME(primitives[i].first_triangle);
      SAME(primitives[i].triangle_count);
    }
    SAME(influences);
    SAME_V(skin_joints);
    SAME_V(joint_from_bind);
    SAME_V(skin_vertices);
    SAME(skin_direct_count);
    SAME_V(skin_bind_positions);
    SAME_V(skin_bind_normals);
    SAME_V(skin_indices);
    SAME_V(skin_weights);
    SAME(skinning);
    ASSERT_EQ(a.drivers.size(), b.drivers.size());
    for (std::size_t i = 0; i < a.drivers.size(); ++i) {
      SAME(drivers[i].joint);
      SAME(drivers[i].measure);
      SAME(drivers[i].bone_axis);
      SAME(drivers[i].axis);
      SAME_V(drivers[i].curve.x);
      SAME_V(drivers[i].curve.y);
      SAME_V(drivers[i].curve.slope);
    }
    ASSERT_EQ(a.bones.size(), b.bones.size());
    for (std::size_t i = 0; i < a.bones.size(); ++i) {
      SAME(bones[i].joint);
      SAME(bones[i].rest_head);
      SAME(bones[i].rest_tail);
    }
    SAME_V(point_rest);
    SAME_V(attach_offsets);
    SAME_V(attach_bone);
    SAME_V(attach_weight);
    SAME_V(point_correction);
    SAME_V(point_rest_distance);
    ASSERT_EQ(a.muscles.size(), b.muscles.size());
    for (std::size_t i = 0; i < a.muscles.size(); ++i) {
      EXPECT_EQ(a.muscles[i].name, b.muscles[i].name);
      SAME(muscles[i].value);
      SAME(muscles[i].driver);
      SAME(muscles[i].basis_offset);
    }
    SAME_V(muscle_basis);
    ASSERT_EQ(a.layers.size(), b.layers.size());
    for (std::size_t i = 0; i < a.layers.size(); ++i) {
      const RigLayer &la = a.layers[i], &lb = b.layers[i];
      EXPECT_EQ(la.name, lb.name);
      SAME(layers[i].kind);
      SAME(layers[i].point_begin);
      SAME(layers[i].point_end);
      SAME(layers[i].muscle_begin);
      SAME(layers[i].muscle_end);
      SAME(layers[i].secondary.frequency);
      SAME(layers[i].secondary.damping_ratio);
      SAME(layers[i].secondary.phi);
      SAME(layers[i].secondary.inv_omega2);
      SAME(layers[i].carrier);
      SAME(layers[i].carrier_from_lattice);
      SAME(layers[i].output_offset);
      ASSERT_EQ(la.ffd == nullptr, lb.ffd == nullptr) << la.name;
      ASSERT_EQ(la.cage == nullptr, lb.cage == nullptr) << la.name;
      ASSERT_EQ(la.polyline == nullptr, lb.polyline == nullptr) << la.name;
      if (la.ffd) ExpectSameFfd(*la.ffd, *lb.ffd, la.name + ".ffd.");
      if (la.cage) {
        const core::CageTable &ca = *la.cage, &cb = *lb.cage;
        ExpectSameVector(ca.rest_cage_points, cb.rest_cage_points, la.name + ".cage.rest_cage_points");
        ExpectSameVector(ca.rest_points, cb.rest_points, la.name + ".cage.rest_points");
        EXPECT_EQ(ca.dense, cb.dense);
        ExpectSameVector(ca.weights, cb.weights, la.name + ".cage.weights");
        ExpectSameVector(ca.row_offsets, cb.row_offsets, la.name + ".cage.row_offsets");
        ExpectSameVector(ca.columns, cb.columns, la.name + ".cage.columns");
        ExpectSameVector(ca.region_rank, cb.region_rank, la.name + ".cage.region_rank");
        ExpectSameVector(ca.region_offsets, cb.region_offsets, la.name + ".cage.region_offsets");
        ExpectSameVector(ca.affine_fit, cb.affine_fit, la.name + ".cage.affine_fit");
        ExpectSameVector(ca.region_quantized, cb.region_quantized, la.name + ".cage.region_quantized");
        ExpectSameVector(ca.region_quantized_offsets, cb.region_quantized_offsets, la.name + ".cage.region_quantized_offsets");
        ExpectSameVector(ca.quantized, cb.quantized, la.name + ".cage.quantized");
      }
      if (la.polyline) {
        const core::PolylineBinding &pa = *la.polyline, &pb = *lb.polyline;
        EXPECT_EQ(pa.point_count, pb.point_count);
        ExpectSameVector(pa.segments, pb.segments, la.name + ".polyline.segments");
        ExpectSameVector(pa.t, pb.t, la.name + ".polyline.t");
        ExpectSameVector(pa.wedge, pb.wedge, la.name + ".polyline.wedge");
        ExpectSameVector(pa.offsets, pb.offsets, la.name + ".polyline.offsets");
      }
    }
    SAME(layer_buffer_size);
    SAME_V(blend.vertices);
    SAME_V(blend.offsets);
    SAME_V(blend.slots);
    SAME_V(blend.weights);
    SAME_V(blend.skin_slot);
    ASSERT_EQ(a.contacts.size(), b.contacts.size());
    for (std::size_t i = 0; i < a.contacts.size(); ++i) {
      SAME(contacts[i].layer);
      SAME(contacts[i].parent_bone);
      SAME(contacts[i].child_bone);
      SAME(contacts[i].contact);
      SAME(contacts[i].preserve_volume);
      SAME(contacts[i].gap);
      SAME(contacts[i].rest_volume);
      SAME(contacts[i].rest_area);
      SAME(contacts[i].rest_radius);
      SAME_V(contacts[i].vertices);
      SAME_V(contacts[i].side);
      SAME_V(contacts[i].bulge);
      SAME_V(contacts[i].rest_offset);
      SAME(contacts[i].rest_bend);
      SAME_V(contacts[i].triangles);
    }
    ASSERT_EQ(a.correctives.size(), b.correctives.size());
    for (std::size_t i = 0; i < a.correctives.size(); ++i) {
      SAME(correctives[i].layer);
      SAME_V(correctives[i].joints);
      SAME(correctives[i].kernel);
      SAME(correctives[i].radius);
      SAME_V(correctives[i].centers);
      SAME_V(correctives[i].weights);
      SAME_V(correctives[i].linear);
    }
    SAME_V(rest_normal_buffer);
    SAME_V(recompute_vertices);
    SAME_V(recompute_offsets);
    SAME_V(recompute_triangles);
  }
  const RigAsset &a = x, &b = y;
  std::string at = "asset.";
  SAME_V(node_of_joint);
  SAME_V(rest_weights);
  ASSERT_EQ(a.animations.size(), b.animations.size());
  for (std::size_t i = 0; i < a.animations.size(); ++i) {
    EXPECT_EQ(a.animations[i].name, b.animations[i].name);
    SAME(animations[i].duration);
    ASSERT_EQ(a.animations[i].samplers.size(), b.animations[i].samplers.size());
    for (std::size_t s = 0; s < a.animations[i].samplers.size(); ++s) {
      SAME(animations[i].samplers[s].interpolation);
      SAME(animations[i].samplers[s].components);
      SAME_V(animations[i].samplers[s].times);
      SAME_V(animations[i].samplers[s].values);
    }
    ASSERT_EQ(a.animations[i].channels.size(), b.animations[i].channels.size());
    for (std::size_t c = 0; c < a.animations[i].channels.size(); ++c) {
      SAME(animations[i].channels[c].sampler);
      SAME(animations[i].channels[c].joint);
      SAME(animations[i].channels[c].path);
      SAME(animations[i].channels[c].weights_offset);
    }
  }
}
#undef SAME
#undef SAME_V

// ---- assets

std::span<const std::byte> Span(const std::vector<std::byte>& v) { return {v.data(), v.size()}; }

RigAsset Read(const std::vector<std::byte>& bytes) {
  RigAsset a;
  std::string why;
  EXPECT_TRUE(ReadRigAsset(Span(bytes), &a, &why)) << why;
  return a;
}

// Why a file is rejected ("" when it is accepted).
std::string Rejection(std::span<const std::byte> bytes) {
  RigAsset a;
  std::string why;
  if (ReadRigAsset(bytes, &a, &why)) return "";
  return why.empty() ? "(no reason)" : why;
}

// A box cage of 8 points around [lo, hi].
core::Cage BoxCage(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  core::Cage cage;
  cage.mesh.positions.resize(8, 3);
  for (int i = 0; i < 8; ++i)
    cage.mesh.positions.row(i) << (i & 1 ? hi.x() : lo.x()), (i & 2 ? hi.y() : lo.y()), (i & 4 ? hi.z() : lo.z());
  const std::int32_t faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : faces) cage.mesh.AddFace(f);
  return cage;
}

// A small tube arm with a layer of every kind: a joint lattice with a driven muscle and secondary
// motion (contact and volume on), a bone lattice, a cage, a polyline and a travelling lattice; and
// one animation of every interpolation.
struct Everything {
  Scene scene;
  RigAsset asset;
};

Everything MakeEverything(float ring_step = 0.25f, int sides = 8, double cage_tolerance = 0.0) {
  TubeArm arm;
  arm.ring_step = ring_step;
  arm.sides = sides;
  Everything e;
  e.scene = MakeTubeArmScene(arm);
  RigDefinition def;
  def.source = "everything.rig.json";
  def.skinning = SkinningMethod::kDualQuaternion;
  LayerDef elbow = TubeJointLattice(arm, "elbow", arm.elbow);
  MuscleDef creasing;
  creasing.name = "creasing";
  creasing.value = 0.3;
  creasing.driver.joint = "elbow";
  creasing.driver.curve_x = {0.0, 1.0, 2.6};
  creasing.driver.curve_y = {0.0, 0.4, 1.0};
  elbow.muscles.push_back(creasing);
  elbow.secondary.frequency = 3.0;
  def.layers.push_back(elbow);
  LayerDef upper;
  upper.name = "upper";
  upper.kind = LayerDefKind::kBoneLattice;
  upper.joint = "shoulder";
  const double W = 1.1 * arm.radius;
  upper.lattice.origin = Eigen::Vector3d(0.5, -W, -W);
  upper.lattice.axes = Eigen::Matrix3d::Zero();
  upper.lattice.axes.col(0) = Eigen::Vector3d(0, 2 * W, 0);
  upper.lattice.axes.col(1) = Eigen::Vector3d(0, 0, 2 * W);
  upper.lattice.axes.col(2) = Eigen::Vector3d(arm.elbow - 1.5, 0, 0);
  upper.lattice.divisions = {2, 2, 4};
  upper.lattice.degree = {2, 2, 3};
  def.layers.push_back(upper);
  LayerDef cage;
  cage.name = "wrist_cage";
  cage.kind = LayerDefKind::kCage;
  cage.cage = BoxCage(Eigen::Vector3f(arm.wrist - 0.8f, -0.7f, -0.7f), Eigen::Vector3f(arm.wrist + 0.6f, 0.7f, 0.7f));
  cage.cage_level = 1;
  cage.cage_tolerance = cage_tolerance;
  cage.margin = 0.02;
  cage.attachments.assign(8, {{"wrist", 1.0}});
  def.layers.push_back(cage);
  LayerDef chain;
  chain.name = "chain";
  chain.kind = LayerDefKind::kPolyline;
  chain.chain = {"elbow", "wrist", "hand_end"};
  def.layers.push_back(chain);
  LayerDef mouse;
  mouse.name = "mouse";
  mouse.kind = LayerDefKind::kTravelling;
  mouse.joint = "wrist";
  mouse.lattice.origin = Eigen::Vector3d(5.0, -0.7, -0.7);
  mouse.lattice.axes = Eigen::Matrix3d::Zero();
  mouse.lattice.axes.col(0) = Eigen::Vector3d(0, 1.4, 0);
  mouse.lattice.axes.col(1) = Eigen::Vector3d(0, 0, 1.4);
  mouse.lattice.axes.col(2) = Eigen::Vector3d(1.0, 0, 0);
  mouse.lattice.divisions = {2, 2, 2};
  mouse.lattice.degree = {2, 2, 2};
  mouse.displacements.assign(27, Eigen::Vector3d::Zero());
  mouse.displacements[13] = Eigen::Vector3d(0, 0.2, 0);
  def.layers.push_back(mouse);
  CorrectiveDef corrective;  // a pose-space corrective set over the elbow: the rest and one bent example
  corrective.layer = elbow.name;
  corrective.joints = {"elbow"};
  corrective.kernel = RbfKernel::kGaussian;
  corrective.radius = 0.7;
  corrective.features = {{0.0, 0.0, 0.0}, {0.0, 0.0, 1.2}};
  corrective.offsets.assign(2, std::vector<Eigen::Vector3d>(3 * 3 * 13, Eigen::Vector3d::Zero()));
  for (auto& g : corrective.offsets[1]) g = Eigen::Vector3d(0.01, 0.02, -0.03);
  def.correctives.push_back(corrective);
  core::SerialRunner serial;
  Rig rig = BuildRig(e.scene, def, {}, serial);
  // Animations: one sampler of each interpolation and path.
  Animation an;
  an.name = "wave";
  AnimationSampler step, linear, cubic;
  step.interpolation = Interpolation::kStep;
  step.times = {0.0f, 0.5f};
  step.components = 3;
  step.values = {0, 0, 0, 0.1f, 0, 0};
  linear.interpolation = Interpolation::kLinear;
  linear.times = {0.0f, 1.0f};
  linear.components = 4;
  linear.values = {0, 0, 0, 1, 0, 0, 0.7071f, 0.7071f};
  cubic.interpolation = Interpolation::kCubicSpline;
  cubic.times = {0.0f, 1.0f};
  cubic.components = 3;
  cubic.values = {0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0, 1.1f, 1, 1, 0, 0, 0};
  an.samplers = {step, linear, cubic};
  an.channels = {{0, 2, ChannelPath::kTranslation, 0}, {1, 1, ChannelPath::kRotation, 0}, {2, 0, ChannelPath::kScale, 0}};
  an.duration = 1.0f;
  e.scene.animations.push_back(an);
  e.asset = MakeRigAsset(e.scene, std::move(rig));
  return e;
}

const RigAsset& EverythingAsset() {
  static const Everything e = MakeEverything();
  return e.asset;
}

TEST(RigAsset, EveryTableRoundTripsFieldByField) {
  const RigAsset& a = EverythingAsset();
  // The rig holds a layer of every kind, drivers, muscles, contacts, a blend and an animation.
  std::set<LayerKind> kinds;
  for (const RigLayer& l : a.rig.layers) kinds.insert(l.kind);
  EXPECT_EQ(kinds.size(), 4u);
  EXPECT_FALSE(a.rig.drivers.empty());
  EXPECT_FALSE(a.rig.muscles.empty());
  EXPECT_FALSE(a.rig.contacts.empty());
  EXPECT_FALSE(a.rig.correctives.empty());
  EXPECT_FALSE(a.rig.blend.vertices.empty());
  EXPECT_FALSE(a.rig.recompute_vertices.empty());
  EXPECT_FALSE(a.rig.rest_normal_buffer.empty());
  bool secondary = false;
  for (const RigLayer& l : a.rig.layers) secondary |= l.secondary.enabled();
  EXPECT_TRUE(secondary);
  std::string why;
  ASSERT_TRUE(a.IsValid(&why)) << why;
  const std::vector<std::byte> bytes = RigAssetBytes(a);
  const RigAsset b = Read(bytes);
  ExpectSameAsset(a, b);
  EXPECT_EQ(RigAssetBytes(b), bytes);  // and writing it again gives the same bytes
}

// Strings of a rig longer than std::string keeps in place: each its own allocation when loaded.
std::size_t LongStrings(const RigAsset& a) {
  const std::size_t in_place = std::string().capacity();
  std::size_t n = 0;
  auto count = [&](const std::string& s) { n += s.size() > in_place; };
  for (const std::string& s : a.rig.skeleton.names) count(s);
  for (const RigPrimitive& p : a.rig.primitives) count(p.name);
  for (const RigMuscle& m : a.rig.muscles) count(m.name);
  for (const RigLayer& l : a.rig.layers) count(l.name);
  for (const Animation& an : a.animations) count(an.name);
  return n;
}

// Every table of a loaded rig lies in its storage block.
void ExpectInStorage(const RigAsset& a) {
  const std::byte* lo = a.rig.storage.data();
  const std::byte* hi = lo + a.rig.storage.size();
  ASSERT_NE(lo, nullptr);
  std::size_t tables = 0, outside = 0;
  auto in = [&](const auto& t) {
    if (t.empty()) return;
    ++tables;
    const auto* p = reinterpret_cast<const std::byte*>(t.data());
    outside += !(p >= lo && p + t.size() * sizeof(t[0]) <= hi);
  };
  const Rig& r = a.rig;
  in(r.skeleton.names), in(r.skeleton.parents), in(r.skeleton.rest), in(r.rest_world_from_joint), in(r.rest_positions);
  in(r.rest_normals), in(r.triangles), in(r.skin_indices), in(r.skin_weights), in(r.point_rest), in(r.layers);
  in(r.blend.weights), in(r.contacts), in(r.recompute_triangles), in(a.animations), in(a.node_of_joint);
  for (const RigLayer& l : r.layers) {
    if (l.ffd) in(l.ffd->s), in(l.ffd->order), in(l.ffd->basis[2]);
    if (l.cage) in(l.cage->weights), in(l.cage->rest_points), in(l.cage->row_offsets), in(l.cage->columns);
    if (l.cage) in(l.cage->region_rank), in(l.cage->region_offsets), in(l.cage->affine_fit);
    if (l.cage) in(l.cage->region_quantized), in(l.cage->region_quantized_offsets), in(l.cage->quantized);
    if (l.polyline) in(l.polyline->offsets);
    const void* table = l.ffd ? static_cast<const void*>(l.ffd.get()) : l.cage ? static_cast<const void*>(l.cage.get()) : l.polyline.get();
    outside += !(static_cast<const std::byte*>(table) >= lo && static_cast<const std::byte*>(table) < hi);
  }
  for (const RigContact& c : r.contacts) in(c.vertices), in(c.bulge);
  for (const Animation& an : a.animations)
    for (const AnimationSampler& s : an.samplers) in(s.times), in(s.values);
  EXPECT_GT(tables, 20u);
  EXPECT_EQ(outside, 0u) << "of " << tables << " tables";
}

// Loading is one allocation: the block every table is placed in (strings longer than std::string
// holds in place add one each; these rigs' names are all short), whatever the vertex count: the
// same rig (a layer of every kind) on a skin of 10 times the vertices, and with its cage layer in
// the compressed layout (region ranks, offsets and the affine fit in the block too). Validation
// allocates nothing.
TEST(RigAsset, LoadingIsOneAllocation) {
  std::size_t vertices[2] = {0, 0};
  for (int kind = 0; kind < 3; ++kind) {
    const bool fine = kind == 1, compressed = kind == 2;
    const Everything e = fine ? MakeEverything(0.05f, 24) : MakeEverything(0.25f, 8, compressed ? 0.2 : 0.0);
    std::size_t compressed_layers = 0;
    for (const RigLayer& l : e.asset.rig.layers) compressed_layers += l.cage && l.cage->compressed();
    EXPECT_EQ(compressed_layers, compressed ? 1u : 0u);
    const std::vector<std::byte> bytes = RigAssetBytes(e.asset);
    RigAsset a;
    std::string why;
    std::size_t allocations = 0;
    {
      const exo::test::AllocationCounter counter;
      ASSERT_TRUE(ReadRigAsset(Span(bytes), &a, &why)) << why;
      allocations = counter.allocations();
    }
    if (kind < 2) vertices[kind] = a.rig.vertex_count;
    EXPECT_EQ(LongStrings(a), 0u);
    EXPECT_EQ(allocations, 1u) << a.rig.vertex_count << " vertices" << (compressed ? ", compressed cage" : "");
    ExpectInStorage(a);
    ExpectSameAsset(e.asset, a);
  }
  EXPECT_GE(vertices[1], 10 * vertices[0]);
}

// A copy of a loaded rig owns its tables (the block's tables are copied, layer tables too): it
// outlives the asset and poses as the loaded rig does; moving the asset keeps its tables in place.
TEST(RigAsset, ACopyOfALoadedRigOutlivesTheAsset) {
  const std::vector<std::byte> bytes = RigAssetBytes(EverythingAsset());
  RigInstance in;
  core::SerialRunner serial;
  std::vector<Vec3f> loaded;
  Rig copy;
  {
    RigAsset a = Read(bytes);
    const std::byte* block = a.rig.storage.data();
    RigAsset moved = std::move(a);
    EXPECT_EQ(moved.rig.storage.data(), block);
    EXPECT_TRUE(moved.rig.rest_positions.viewing());
    copy = moved.rig;
    EXPECT_FALSE(copy.rest_positions.viewing());
    for (const RigLayer& l : copy.layers) EXPECT_TRUE((l.ffd ? l.ffd.use_count() : l.cage ? l.cage.use_count() : l.polyline.use_count()) > 0) << l.name;
    in.Resize(moved.rig);
    in.SetRest(moved.rig);
    in.locals[1].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(0.9f, Eigen::Vector3f::UnitZ()));
    ASSERT_TRUE(EvaluateRig(moved.rig, in, 0.0, serial));
    loaded.assign(in.positions().begin(), in.positions().end());
  }
  copy.storage = core::TableStorage();  // the copy needs no block
  RigInstance again;
  again.Resize(copy);
  again.SetRest(copy);
  again.locals[1].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(0.9f, Eigen::Vector3f::UnitZ()));
  ASSERT_TRUE(EvaluateRig(copy, again, 0.0, serial));
  ASSERT_EQ(again.positions().size(), loaded.size());
  EXPECT_EQ(std::memcmp(again.positions().data(), loaded.data(), loaded.size() * sizeof(Vec3f)), 0);
}

// The frame docs/runtime.md and tools/examples give, on a loaded rig with a layer of every kind
// (a travelling lattice too), contacts, correctives, secondary motion and an animation of every
// interpolation: SetRest, SamplingJob with a cursor, EvaluateRig — allocates nothing after the
// instance and the cursor are sized, on a pool or serially.
TEST(RigAsset, TheDocumentedFrameOfALoadedRigAllocatesNothing) {
  const RigAsset a = Read(RigAssetBytes(EverythingAsset()));
  ASSERT_FALSE(a.animations.empty());
  const Animation& animation = a.animations[0];
  RigInstance in;
  in.Resize(a.rig);
  std::vector<float> weights = a.rest_weights;
  SamplingCursor cursor;
  cursor.Resize(animation);
  core::ThreadPool pool(2);
  core::SerialRunner serial;
  std::vector<Vec3f> first;
  for (int frame = 0; frame < 30; ++frame) {
    const exo::test::AllocationCounter counter;
    in.SetRest(a.rig);
    const bool sampled = SamplingJob{&animation, 0.05f * static_cast<float>(frame), &cursor, in.locals, weights}.Run();
    const bool evaluated = EvaluateRig(a.rig, in, 1.0 / 60, frame % 2 ? static_cast<core::TaskRunner&>(pool) : serial);
    const std::size_t allocations = counter.allocations();
    ASSERT_TRUE(sampled && evaluated) << "frame " << frame;
    EXPECT_EQ(allocations, 0u) << "frame " << frame;
    if (frame == 0) first.assign(in.positions().begin(), in.positions().end());
  }
  // The animation moved the skin (the frames were not all the rest pose).
  float moved = 0.0f;
  for (std::size_t v = 0; v < first.size(); ++v) moved = std::max(moved, (in.positions()[v] - first[v]).norm());
  EXPECT_GT(moved, 1e-3f);
}

TEST(RigAsset, AutomaticRigsOfTheArmAndTheFoxRoundTrip) {
  std::vector<std::filesystem::path> files = {exo::test::GltfAsset("arm.glb")};
  if (!exo::test::SharedDir().empty()) files.push_back(exo::test::SharedDir() / "assets/Fox/glTF-Binary/Fox.glb");
  else if (exo::test::RequireShared()) FAIL() << "../shared is missing (EXO_REQUIRE_SHARED=1)";
  core::SerialRunner serial;
  for (const auto& file : files) {
    const LoadedCharacter c = LoadGltf(file);
    RigDefinition def = InitRig(c.scene, {}, nullptr, serial);
    def.source = file.string();
    const RigAsset a = MakeRigAsset(c.scene, BuildRig(c.scene, def, {}, serial));
    EXPECT_FALSE(a.rig.layers.empty()) << file;
    EXPECT_FALSE(a.animations.empty()) << file;
    const std::vector<std::byte> bytes = RigAssetBytes(a);
    // One allocation, plus one per string longer than std::string holds in place.
    RigAsset b;
    std::string why;
    std::size_t allocations = 0;
    {
      const exo::test::AllocationCounter counter;
      ASSERT_TRUE(ReadRigAsset(Span(bytes), &b, &why)) << why;
      allocations = counter.allocations();
    }
    EXPECT_EQ(allocations, 1 + LongStrings(b)) << file;
    ExpectInStorage(b);
    ExpectSameAsset(a, b);
  }
}

TEST(RigAsset, EveryPrefixOfAFileIsRejectedWithAReason) {
  const std::vector<std::byte> bytes = RigAssetBytes(EverythingAsset());
  ASSERT_GT(bytes.size(), 1000u);
  for (std::size_t n = 0; n < bytes.size(); ++n) {
    const std::string why = Rejection(std::span<const std::byte>(bytes.data(), n));
    ASSERT_FALSE(why.empty()) << "prefix " << n << " accepted";
    if (n >= kRigAssetHeaderSize) {
      ASSERT_NE(why.find("truncated"), std::string::npos) << n << ": " << why;
    }
  }
  // Prefixes whose header is made to agree (size and checksum rewritten): the section table and
  // the sections must catch them.
  for (std::size_t n = kRigAssetHeaderSize; n < bytes.size(); n += n < 2048 ? 1 : 97) {
    std::vector<std::byte> cut(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(n));
    const std::uint64_t size = n;
    std::memcpy(cut.data() + 24, &size, 8);
    const std::uint64_t sum = RigAssetChecksum(Span(cut));
    std::memcpy(cut.data() + 56, &sum, 8);
    ASSERT_FALSE(Rejection(Span(cut)).empty()) << "resealed prefix " << n << " accepted";
  }
}

TEST(RigAsset, SingleBitFlipsAreRejected) {
  const std::vector<std::byte> bytes = RigAssetBytes(EverythingAsset());
  std::vector<std::byte> f = bytes;
  auto flip = [&](std::size_t at, int bit) { f[at] ^= static_cast<std::byte>(1u << bit); };
  // Every bit of the header and the section table, and a sample of the payload.
  const std::size_t table_end = kRigAssetHeaderSize + 11 * 24;
  std::vector<std::size_t> where;
  for (std::size_t i = 0; i < table_end; ++i) where.push_back(i);
  for (std::size_t i = table_end; i < bytes.size(); i += 61) where.push_back(i);
  for (std::size_t at : where)
    for (int bit = 0; bit < 8; ++bit) {
      flip(at, bit);
      const std::string why = Rejection(Span(f));
      ASSERT_FALSE(why.empty()) << "byte " << at << " bit " << bit;
      flip(at, bit);
    }
  // Flipped and resealed (the checksum made to agree): whatever the bit, the reader either rejects
  // the file or returns a rig that is valid; it never reads out of bounds (ASan in CI).
  std::size_t rejected = 0, tried = 0;
  core::SerialRunner serial;
  for (std::size_t at = kRigAssetHeaderSize; at < bytes.size(); at += 13) {
    const int bit = static_cast<int>(at % 8);
    flip(at, bit);
    const std::uint64_t sum = RigAssetChecksum(Span(f));
    std::memcpy(f.data() + 56, &sum, 8);
    RigAsset a;
    std::string why;
    if (!ReadRigAsset(Span(f), &a, &why)) {
      ++rejected;
      EXPECT_FALSE(why.empty());
    } else {
      ASSERT_TRUE(a.IsValid(&why)) << why;
      RigInstance instance;  // and it evaluates
      instance.Resize(a.rig);
      ASSERT_TRUE(EvaluateRig(a.rig, instance, 1.0 / 60.0, serial)) << "byte " << at;
    }
    ++tried;
    flip(at, bit);
    std::memcpy(f.data() + 56, bytes.data() + 56, 8);
  }
  EXPECT_GT(rejected, 0u);
  EXPECT_EQ(f, bytes);
  std::cout << "resealed bit flips: " << rejected << " of " << tried << " rejected\n";
}

// A hostile asset: `edit` breaks a valid one, the writer writes it as is (valid checksum).
std::string RejectionOf(const std::function<void(RigAsset&)>& edit) {
  RigAsset a = EverythingAsset();
  edit(a);
  return Rejection(Span(RigAssetBytes(a)));
}

// The mutable table of a layer of `kind`.
template <class T>
T& Table(RigAsset& a, LayerKind kind) {
  for (RigLayer& l : a.rig.layers)
    if (l.kind == kind) {
      if constexpr (std::is_same_v<T, core::FfdBinding>) {
        auto copy = std::make_shared<core::FfdBinding>(*l.ffd);
        l.ffd = copy;
        return *copy;
      } else if constexpr (std::is_same_v<T, core::CageTable>) {
        auto copy = std::make_shared<core::CageTable>(*l.cage);
        l.cage = copy;
        return *copy;
      } else {
        auto copy = std::make_shared<core::PolylineBinding>(*l.polyline);
        l.polyline = copy;
        return *copy;
      }
    }
  throw std::runtime_error("no such layer");
}

#define EXPECT_REJECTED(edit, reason)                                              \
  do {                                                                             \
    const std::string why_ = RejectionOf([&](RigAsset& a) { edit; });              \
    EXPECT_NE(why_.find(reason), std::string::npos) << "reason: \"" << why_ << "\""; \
  } while (0)

TEST(RigAsset, HandCraftedHostileFilesAreRejectedNamingTheSectionAndThePlace) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  EXPECT_REJECTED(a.rig.skeleton.parents[1] = 3, "section \"skeleton\": parents: joint 1's parent 3");
  EXPECT_REJECTED(a.node_of_joint[2] = a.node_of_joint[1], "section \"skeleton\": node_of_joint: node");
  EXPECT_REJECTED(a.rig.skeleton.rest[0].rotation.w() = nan, "section \"skeleton\": rest: not a finite number");
  EXPECT_REJECTED(a.rig.triangles[5] = static_cast<std::uint32_t>(a.rig.vertex_count), "section \"skin\": triangles: index");
  EXPECT_REJECTED(a.rig.rest_positions[3].x() = nan, "section \"skin\": rest_positions: value 9 is not a finite number");
  EXPECT_REJECTED(a.rig.rest_positions[3].y() = std::numeric_limits<float>::infinity(), "not a finite number");
  EXPECT_REJECTED(a.rig.skin_indices[0] = static_cast<std::uint16_t>(a.rig.skin_joints.size()), "section \"skin\": skin_indices: index");
  EXPECT_REJECTED(a.rig.skin_joints[0] = 99, "section \"skin\": skin_joints: index 99");
  EXPECT_REJECTED(a.rig.primitives[0].triangle_count += 1, "section \"skin\": primitives: primitive 0");
  EXPECT_REJECTED(a.rig.influences = 9, "section \"skin\": influences: 9 not in 1..8");
  EXPECT_REJECTED(a.rig.skin_direct_count = a.rig.skin_vertices.size() + 1, "section \"skin\": skin_direct_count");
  EXPECT_REJECTED(a.rig.drivers[0].joint = -2, "section \"drivers\": driver 0: joint -2 out of range");
  EXPECT_REJECTED(a.rig.drivers[0].curve.x[1] = 0.0f, "section \"drivers\": driver 0: curve key positions must increase");
  EXPECT_REJECTED(a.rig.attach_bone[4] = static_cast<std::uint16_t>(a.rig.bones.size()), "section \"points\": attach_bone: index");
  EXPECT_REJECTED(a.rig.attach_offsets[3] = a.rig.attach_offsets[2], "section \"points\": attach_offsets not increasing at 3");
  EXPECT_REJECTED(a.rig.bones[0].joint = 4, "section \"points\": bones: bone 0");
  EXPECT_REJECTED(a.rig.muscles[0].driver = 5, "section \"muscles\": muscle 0: driver 5 out of range");
  EXPECT_REJECTED(a.rig.muscles[0].basis_offset = 1u << 30, "section \"layers\"");
  EXPECT_REJECTED(a.rig.layers[0].point_end = 1u << 30, "control points out of range");
  EXPECT_REJECTED(Table<core::FfdBinding>(a, LayerKind::kLattice).cell[0] = 1000, "ffd.cell: cell 1000 at 0 out of range");
  EXPECT_REJECTED(Table<core::FfdBinding>(a, LayerKind::kLattice).order[7] = 1u << 31, "ffd.order: index");
  EXPECT_REJECTED(Table<core::FfdBinding>(a, LayerKind::kLattice).lattice.divisions[0] = 1 << 20, "lattice:");
  EXPECT_REJECTED(Table<core::FfdBinding>(a, LayerKind::kLattice).basis[1].pop_back(), "ffd.basis[1]");
  EXPECT_REJECTED(Table<core::FfdBinding>(a, LayerKind::kLattice).s.pop_back(), "ffd.s, t, u differ in size");
  EXPECT_REJECTED(Table<core::CageTable>(a, LayerKind::kCage).rest_cage_points.pop_back(), "layer 2 (wrist_cage): cage");
  EXPECT_REJECTED(
      {
        core::CageTable& c = Table<core::CageTable>(a, LayerKind::kCage);
        if (c.dense) c.weights.pop_back();
        else c.columns[0] = 1000;
      },
      "cage table");
  EXPECT_REJECTED(Table<core::PolylineBinding>(a, LayerKind::kPolyline).segments[0] = 17, "polyline table: segment index out of range");
  EXPECT_REJECTED(a.rig.layers[4].carrier = 4, "carrier joint out of range");
  EXPECT_REJECTED(a.rig.layers[1].ffd = nullptr, "the bound table does not match the layer's kind");
  EXPECT_REJECTED(a.rig.blend.offsets[17] = a.rig.blend.offsets[16] - 1, "section \"blend\": offsets not increasing at 17");
  EXPECT_REJECTED(a.rig.blend.slots[0] = static_cast<std::uint32_t>(a.rig.layer_buffer_size), "section \"blend\": slots: index");
  EXPECT_REJECTED(a.rig.blend.vertices[0] = 1u << 31, "section \"blend\": vertices: index");
  EXPECT_REJECTED(a.rig.blend.skin_slot[0] = -2, "section \"blend\": skin_slot: index -2");
  EXPECT_REJECTED(a.rig.blend.weights[0] = nan, "section \"blend\": weights: value 0 is not a finite number");
  EXPECT_REJECTED(a.rig.contacts[0].triangles[0] = static_cast<std::uint32_t>(a.rig.contacts[0].vertices.size()),
                  "section \"contacts\": contact 0: triangles: index");
  EXPECT_REJECTED(a.rig.contacts[0].vertices[0] = 1u << 31, "section \"contacts\": contact 0: vertices: index");
  EXPECT_REJECTED(a.rig.contacts[0].side[0] = 2, "section \"contacts\": contact 0: side");
  EXPECT_REJECTED(a.rig.contacts[0].layer = 99, "section \"contacts\": contact 0: layer 99 out of range");
  EXPECT_REJECTED(a.rig.recompute_offsets[2] = a.rig.recompute_offsets[1] - 1, "section \"normals\": recompute_offsets not increasing at 2");
  EXPECT_REJECTED(a.rig.recompute_triangles[0] = 1u << 30, "section \"normals\": recompute_triangles: index");
  EXPECT_REJECTED(a.rig.rest_normal_buffer.pop_back(), "section \"normals\": rest_normal_buffer");
  EXPECT_REJECTED(a.animations[0].channels[0].joint = 4, "section \"animations\": animation 0 (wave): channel 0: joint out of range");
  EXPECT_REJECTED(a.animations[0].channels[1].sampler = 3, "channel 1: sampler out of range");
  EXPECT_REJECTED(a.animations[0].channels[1].path = ChannelPath::kTranslation, "channel 1: 4 components for translation");
  EXPECT_REJECTED(a.animations[0].samplers[2].values.pop_back(), "sampler 2: values do not match the key count");
  EXPECT_REJECTED(a.animations[0].samplers[0].times[1] = 0.0f, "sampler 0: key times must increase strictly");
}

// A rig whose cage layer binds the compressed layout (a budget of 0.2 of the cage's size: the
// 8-point box cage compresses only that coarsely) round-trips field by field, evaluates bit for
// bit as the rig it was compiled from, and hostile region arrays are rejected naming them.
const RigAsset& CompressedCageAsset() {
  static const Everything e = MakeEverything(0.25f, 8, 0.2);
  return e.asset;
}

TEST(RigAsset, CompressedCageTablesRoundTripEvaluateAlikeAndHostileRegionsAreRejected) {
  const RigAsset& a = CompressedCageAsset();
  const RigLayer* cage = nullptr;
  for (const RigLayer& l : a.rig.layers)
    if (l.kind == LayerKind::kCage) cage = &l;
  ASSERT_NE(cage, nullptr);
  ASSERT_TRUE(cage->cage->compressed());
  EXPECT_GT(cage->cage->region_count(), 0u);
  std::size_t low_rank = 0;
  for (int rank : cage->cage->region_rank) low_rank += rank >= 0;
  EXPECT_GT(low_rank, 0u);
  const std::vector<std::byte> bytes = RigAssetBytes(a);
  const RigAsset b = Read(bytes);
  ExpectSameAsset(a, b);
  EXPECT_EQ(RigAssetBytes(b), bytes);
  // The same bits from the rig as built and as read, at a bent elbow and wrist.
  core::SerialRunner serial;
  std::vector<Vec3f> out[2];
  for (int k = 0; k < 2; ++k) {
    const Rig& rig = k ? b.rig : a.rig;
    RigInstance instance;
    instance.Resize(rig);
    instance.locals[1].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(1.0f, Eigen::Vector3f::UnitZ()));
    instance.locals[2].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(0.6f, Eigen::Vector3f::UnitY()));
    ASSERT_TRUE(EvaluateRig(rig, instance, 1.0 / 60.0, serial));
    out[k].assign(instance.positions().begin(), instance.positions().end());
  }
  ASSERT_EQ(out[0].size(), out[1].size());
  EXPECT_EQ(std::memcmp(out[0].data(), out[1].data(), out[0].size() * sizeof(Vec3f)), 0);
  // Hostile region arrays (the writer writes them as they are, with a valid checksum).
  auto rejection = [&](const std::function<void(core::CageTable&)>& edit) {
    RigAsset h = a;
    edit(Table<core::CageTable>(h, LayerKind::kCage));
    return Rejection(Span(RigAssetBytes(h)));
  };
  auto expect = [&](const std::function<void(core::CageTable&)>& edit, const std::string& reason) {
    const std::string why = rejection(edit);
    EXPECT_NE(why.find("section \"layers\": layer 2 (wrist_cage): cage table: " + reason), std::string::npos) << why << " (expected " << reason << ")";
  };
  expect([](core::CageTable& c) { c.region_rank[0] = core::CageTable::kMaxRank + 1; }, "compressed table: region rank out of range");
  expect([](core::CageTable& c) { c.region_rank[0] = -2; }, "compressed table: region rank out of range");
  expect([](core::CageTable& c) { c.region_rank[0] += 1; }, "compressed table: region 0 size disagrees with its rank");
  expect([](core::CageTable& c) { c.region_rank.push_back(0); }, "compressed table: #regions ranks");
  expect([](core::CageTable& c) { c.region_offsets[0] = 4; }, "compressed table: #regions ranks");
  expect([](core::CageTable& c) { c.region_offsets.back() += 8; }, "compressed table: region 0 size disagrees with its rank");
  expect([](core::CageTable& c) { c.region_offsets.back() = ~std::uint64_t{0}; }, "compressed table: region 0 size disagrees with its rank");
  expect([](core::CageTable& c) { c.weights.pop_back(); }, "compressed table: offsets disagree with weights");
  expect([](core::CageTable& c) { c.affine_fit.pop_back(); }, "compressed table: affine fit must be 4·#C");
  expect([](core::CageTable& c) { c.dense = true; }, "compressed table with dense or CSR arrays");
  expect([](core::CageTable& c) { c.region_offsets.clear(); }, "region arrays without region offsets");
  // Version 5's int16 regions.
  expect([](core::CageTable& c) { c.region_quantized[0] = 2; }, "compressed table: region encoding must be 0, or 1 with a rank of 1 or more");
  expect([](core::CageTable& c) { c.region_quantized.pop_back(); }, "compressed table: #regions encodings and #regions+1 int16 offsets");
  expect([](core::CageTable& c) { c.region_quantized_offsets[0] = 1; }, "compressed table: #regions encodings and #regions+1 int16 offsets");
  expect([](core::CageTable& c) { c.quantized.push_back(7); }, "compressed table: int16 offsets disagree with the int16 values");
  expect([](core::CageTable& c) {
    c.region_quantized_offsets.back() += 16;
    c.quantized.resize(c.quantized.size() + 16);
  }, "compressed table: region 0 int16 size disagrees with its rank");
  EXPECT_NE(rejection([](core::CageTable& c) { c.affine_fit[3] = std::numeric_limits<float>::quiet_NaN(); })
                .find("cage.affine_fit: value 3 is not a finite number"),
            std::string::npos);
  EXPECT_NE(rejection([](core::CageTable& c) { c.weights[0] = std::numeric_limits<float>::infinity(); })
                .find("cage.weights: value 0 is not a finite number"),
            std::string::npos);
}

// Unusual but consistent files (tables left out that the runtime treats as optional) are read
// and evaluate.
TEST(RigAsset, FilesWithoutTheOptionalTablesReadAndEvaluate) {
  const std::vector<std::function<void(RigAsset&)>> edits = {
      [](RigAsset& a) { a.rig.skin_bind_normals.clear(); },
      [](RigAsset& a) { a.rig.rest_normal_buffer.clear(); },
      [](RigAsset& a) {
        a.rig.rest_normals.clear();
        a.rig.skin_bind_normals.clear();
        a.rig.rest_normal_buffer.clear();
      },
      [](RigAsset& a) { a.animations.clear(); },
      [](RigAsset& a) { a.rig.contacts.clear(); },
  };
  core::SerialRunner serial;
  for (std::size_t i = 0; i < edits.size(); ++i) {
    RigAsset a = EverythingAsset();
    edits[i](a);
    RigAsset b;
    std::string why;
    ASSERT_TRUE(ReadRigAsset(Span(RigAssetBytes(a)), &b, &why)) << i << ": " << why;
    RigInstance instance;
    instance.Resize(b.rig);
    instance.locals[1].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(1.0f, Eigen::Vector3f::UnitZ()));
    ASSERT_TRUE(EvaluateRig(b.rig, instance, 1.0 / 60.0, serial)) << i;
    for (const Vec3f& p : instance.positions()) ASSERT_TRUE(p.allFinite()) << i;
  }
}

// Raw edits of a valid file, resealed.
struct RawFile {
  std::vector<std::byte> bytes = RigAssetBytes(EverythingAsset());
  template <class T>
  T Get(std::size_t at) const {
    T v;
    std::memcpy(&v, bytes.data() + at, sizeof(T));
    return v;
  }
  template <class T>
  void Set(std::size_t at, T v) {
    std::memcpy(bytes.data() + at, &v, sizeof(T));
  }
  void Seal() { Set<std::uint64_t>(56, RigAssetChecksum(Span(bytes))); }
  std::size_t SectionOffset(int i) const { return static_cast<std::size_t>(Get<std::uint64_t>(kRigAssetHeaderSize + 24 * static_cast<std::size_t>(i) + 8)); }
  std::string Rejected() {
    Seal();
    return Rejection(Span(bytes));
  }
};

TEST(RigAsset, HugeCountsBadSectionTablesAndOtherVersionsAreRejected) {
  {  // the skin's first array after vertex_count: rest_positions' count
    RawFile f;
    f.Set<std::uint64_t>(f.SectionOffset(1) + 8, 1ull << 60);
    EXPECT_NE(f.Rejected().find("section \"skin\": rest_positions: count 1152921504606846976 needs more than"), std::string::npos)
        << f.Rejected();
  }
  {  // the skeleton's parents count, 2^64 − 1
    RawFile f;
    f.Set<std::uint64_t>(f.SectionOffset(0), ~0ull);
    EXPECT_NE(f.Rejected().find("section \"skeleton\": parents: count"), std::string::npos) << f.Rejected();
  }
  {  // the layers' count
    RawFile f;
    f.Set<std::uint64_t>(f.SectionOffset(5) + 8, 1ull << 40);
    EXPECT_NE(f.Rejected().find("section \"layers\": layers: count"), std::string::npos) << f.Rejected();
  }
  {  // a section beyond the end of the file
    RawFile f;
    f.Set<std::uint64_t>(kRigAssetHeaderSize + 24 * 9 + 16, 1ull << 62);
    EXPECT_NE(f.Rejected().find("section \"animations\": bytes ["), std::string::npos) << f.Rejected();
  }
  {  // overlapping sections
    RawFile f;
    f.Set<std::uint64_t>(kRigAssetHeaderSize + 24 * 3 + 8, f.SectionOffset(2));
    EXPECT_NE(f.Rejected().find("section \"points\": offset"), std::string::npos) << f.Rejected();
  }
  {  // a section longer than its fields
    RawFile f;
    const std::size_t e = kRigAssetHeaderSize + 24 * 8 + 16;
    f.Set<std::uint64_t>(e, f.Get<std::uint64_t>(e) + 1);
    EXPECT_NE(f.Rejected().find("section \"normals\": 1 bytes left over"), std::string::npos) << f.Rejected();
  }
  {  // a wrong tag
    RawFile f;
    f.Set<std::uint32_t>(kRigAssetHeaderSize + 24 * 6, 0x44434241u);
    EXPECT_NE(f.Rejected().find("section \"blend\": entry 6 of the table has the wrong tag"), std::string::npos) << f.Rejected();
  }
  {  // another format version names both
    RawFile f;
    f.Set<std::uint32_t>(8, 2);
    EXPECT_EQ(f.Rejected(), "header: format version 2, this build reads version 5");
    EXPECT_EQ(RigAssetFileVersion(Span(f.bytes)), 2u);
  }
  {  // the other byte order
    RawFile f;
    f.Set<std::uint32_t>(12, 0x04030201u);
    EXPECT_NE(f.Rejected().find("byte order"), std::string::npos) << f.Rejected();
  }
  {  // not a compiled rig
    RawFile f;
    f.bytes[1] = std::byte{'Y'};
    EXPECT_NE(f.Rejected().find("bad magic"), std::string::npos);
  }
  {  // a corrupt payload byte, checksum not resealed
    RawFile f;
    f.bytes[f.bytes.size() / 2] ^= std::byte{0x10};
    EXPECT_EQ(Rejection(Span(f.bytes)), "header: checksum mismatch (the file is corrupt)");
  }
}

// The compiled rig must hold every field of the tables it stores. A field added to one of them
// changes its size (on the x86-64 libstdc++ build CI runs), which fails here: store the field in
// rig/src/rig_asset_format.h (and the round trip above), list it in docs/asset.md, then update
// the size.
TEST(RigAsset, TheStoredStructuresHaveTheFieldsTheFormatKnows) {
#if defined(__x86_64__) && defined(__GLIBCXX__)
  const char* kMessage = "a stored structure changed: update rig/src/rig_asset_format.h and docs/asset.md, then this size";
  EXPECT_EQ(sizeof(rig::Rig), 1584u) << kMessage;  // (with Rig::build_cache, which is not stored)
  EXPECT_EQ(sizeof(rig::RigCorrective), 176u) << kMessage;
  EXPECT_EQ(sizeof(rig::RigLayer), 224u) << kMessage;
  EXPECT_EQ(sizeof(rig::RigContact), 240u) << kMessage;
  EXPECT_EQ(sizeof(rig::RigBlendTable), 200u) << kMessage;
  EXPECT_EQ(sizeof(rig::Driver), 152u) << kMessage;
  EXPECT_EQ(sizeof(rig::DriverCurve), 120u) << kMessage;
  EXPECT_EQ(sizeof(rig::RigBone), 28u) << kMessage;
  EXPECT_EQ(sizeof(rig::RigMuscle), 48u) << kMessage;
  EXPECT_EQ(sizeof(rig::RigPrimitive), 56u) << kMessage;
  EXPECT_EQ(sizeof(rig::RigSecondary), 28u) << kMessage;
  EXPECT_EQ(sizeof(core::FfdBinding), 440u) << kMessage;
  EXPECT_EQ(sizeof(core::FfdLattice), 84u) << kMessage;
  // 448: every field but the runtime's none (version 4 stores the compressed layout's
  // region_rank, region_offsets and affine_fit too; version 5 its int16 regions' region_quantized,
  // region_quantized_offsets and quantized).
  EXPECT_EQ(sizeof(core::CageTable), 448u) << kMessage;
  EXPECT_EQ(sizeof(core::PolylineBinding), 168u) << kMessage;
  EXPECT_EQ(sizeof(rig::Skeleton), 120u) << kMessage;
  EXPECT_EQ(sizeof(rig::Transform), 48u) << kMessage;
  EXPECT_EQ(sizeof(rig::Animation), 120u) << kMessage;
  EXPECT_EQ(sizeof(rig::AnimationSampler), 96u) << kMessage;
  EXPECT_EQ(sizeof(rig::AnimationChannel), 16u) << kMessage;
#else
  GTEST_SKIP() << "sizes are checked on x86-64 with libstdc++";
#endif
}

}  // namespace
}  // namespace exo::rig
