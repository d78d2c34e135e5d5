// exo/rig/offline/rig_definition.h — the editable description of a rig: what `NAME.rig.json`
// holds (docs/rig.md), what `exo rig init` writes and exo-viewer edits, and what BuildRig
// (rig_build.h) binds into the runtime exo::rig::Rig.
//
// Joints are referred to by glTF node name, or as nodes[N] (node_names.h). Geometry is in the character's rest world space. Every field
// has a default, so a definition written by hand may leave most of them out.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "exo/core/offline/cage_bind.h"
#include "exo/rig/rig.h"

namespace exo::rig {

inline constexpr int kRigSchemaVersion = 1;

/// A driver: an angle of a joint's rotation relative to its rest rotation, through a curve.
struct DriverDef {
  std::string joint;                              ///< the measured joint (node_names.h reference)
  DriverMeasure measure = DriverMeasure::kBend;
  /// kSwing: the joint-local axis the swing is measured about; default: the bend axis the builder
  /// derives (perpendicular to the bone, the child's main bend direction at rest).
  std::optional<Eigen::Vector3d> axis;
  /// Keys of the monotone curve angle (radians) → drive; default (0, 0) and (π/2, 1).
  std::vector<double> curve_x{0.0, 1.5707963267948966};
  std::vector<double> curve_y{0.0, 1.0};
};

/// A muscle channel of a lattice layer (Maya's flexor parameters; docs/rig.md gives each one's
/// offset field): value · drive · basis.
///  - joint lattices: "creasing", "rounding", "length_in", "length_out", "width_left", "width_right";
///  - bone lattices: "bicep", "tricep", "width_left", "width_right" (the bulge region is the
///    layer's length_in/length_out shape parameters).
struct MuscleDef {
  std::string name;
  double value = 0.0;
  DriverDef driver;
};

/// Spring–damper secondary motion of a layer's control points (off when frequency is 0).
struct SecondaryDef {
  double frequency = 0.0;      ///< Hz
  double damping_ratio = 0.5;  ///< ζ
};

enum class LayerDefKind : std::uint8_t {
  kJointLattice,  ///< FFD lattice spanning a parent bone and a child bone across their joint
  kBoneLattice,   ///< FFD lattice riding one bone
  kCage,          ///< Catmull-Clark cage, each cage vertex attached to bones with weights
  kPolyline,      ///< a chain of joints as a polyline
  kTravelling,    ///< FFD lattice carried by a node through the skin, re-bound every frame
};
const char* ToString(LayerDefKind k);  ///< "joint_lattice", "bone_lattice", "cage", "polyline", "travelling_lattice"

/// A lattice box in rest world space: origin + axes (columns S, T, U; U runs along the bone for
/// joint and bone lattices), clamped uniform B-spline of the given divisions and degrees.
struct LatticeBox {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();
  std::array<int, 3> divisions{2, 2, 12};  ///< control points per axis − 1
  std::array<int, 3> degree{2, 2, 3};
};

struct LayerDef {
  std::string name;
  LayerDefKind kind = LayerDefKind::kJointLattice;
  bool enabled = true;

  /// joint_lattice: the articulated joint (its bone is the child bone; its parent's bone the parent
  /// bone). bone_lattice: the bone's joint. travelling_lattice: the carrier node. cage (optional):
  /// the joint whose skin it reaches, β scaled by the vertex's skin weight on it (smoothstep over
  /// [0, ½]); empty: every skin vertex inside the cage.
  std::string joint;
  /// Where `joint`'s bone ends: a child joint's reference; empty: its only skinned child, else the
  /// builder's estimate from the skin (docs/rig.md).
  std::string end_joint;

  // Lattices (joint, bone, travelling).
  LatticeBox lattice;
  /// joint_lattice: the axial parameters (along U, in [0, 1]) where the child weight of the
  /// control planes ramps from 0 to 1 (smoothstep); default: the whole lattice.
  double blend_start = 0.0, blend_end = 1.0;
  /// joint_lattice: the two sides of the bend press flat against each other instead of passing
  /// through (contact), and the joint's region keeps its rest volume (RigContact in rig.h).
  bool contact = true, preserve_volume = true;
  /// joint_lattice: the relative drift of the region's volume the volume step leaves (τ of
  /// RigContact::volume_tolerance): the step restores d − τ tanh(d/τ) of the relative deficit d.
  double volume_tolerance = 0.03;
  /// bone_lattice: the bulge region of the muscles, [length_in, 1 − length_out] along U.
  double length_in = 0.1, length_out = 0.1;

  // Every layer.
  /// Width of the border ramp of the layer's blend weight β, as a fraction of the layer's
  /// parametric extent (0 < margin ≤ 0.5): β = smoothstep of the distance to the border.
  double margin = 0.15;
  /// Chain correction strength in [0, 1] (rig.h): 1 for joint lattices and cages by default, 0 for
  /// bone lattices (where it does nothing: their points ride one bone).
  std::optional<double> correction;
  std::vector<MuscleDef> muscles;
  SecondaryDef secondary;
  /// Rest control point edits (bind-pose drags): one offset per control point, or empty.
  std::vector<Eigen::Vector3d> point_offsets;
  /// Explicit attachments per control point: (joint reference, weight) lists, weights summing to 1.
  /// Empty: derived (joint lattice: its planes' parent/child weights; bone lattice: the bone).
  /// Cages: required per cage vertex, or derived from the skin weights of the nearest skin
  /// vertices when empty.
  std::vector<std::vector<std::pair<std::string, double>>> attachments;

  // Cage.
  core::Cage cage;              ///< the rest cage (closed polygon mesh, creases, corners)
  int cage_level = 2;           ///< Catmull-Clark refinement level (0..6)
  /// Error budget of the cage's table, relative to the cage's size, in [0, 0.5] (0: the exact
  /// table; > 0: the compressed layout within it, core::CageBindOptions::tolerance).
  double cage_tolerance = 0.0;

  // Polyline.
  std::vector<std::string> chain;  ///< joints, root to tip, ≥ 2
  /// Vertices within this distance of the chain are reached (0: the skin weights decide: vertices
  /// whose dominant influences are chain joints).
  double polyline_radius = 0.0;

  // Travelling lattice.
  /// Control point displacements in the lattice's own frame (the bump it carries), one per control
  /// point or empty.
  std::vector<Eigen::Vector3d> displacements;
};

/// A pose-space corrective set (filled by `exo fit`): per example pose, control point offsets in
/// their bones' frames, interpolated with radial basis functions (docs/fit.md).
struct CorrectiveDef {
  std::string layer;                          ///< the layer whose control points it offsets
  std::vector<std::string> joints;            ///< the joints whose rotations are the pose features
  std::vector<std::vector<double>> features;  ///< #E feature vectors (3 per joint)
  std::vector<std::vector<Eigen::Vector3d>> offsets;  ///< #E × #points offsets
  RbfKernel kernel = RbfKernel::kLinear;      ///< the radial basis φ
  double radius = 1.0;                        ///< σ of the Gaussian kernel (radians)
};

struct RigDefinition {
  int schema_version = kRigSchemaVersion;
  std::filesystem::path character;   ///< the glTF, relative to the rig file's folder
  std::string character_sha256;      ///< lowercase hex SHA-256 of the glTF file's bytes
  SkinningMethod skinning = SkinningMethod::kLinear;  ///< the fallback skinning
  std::vector<LayerDef> layers;
  std::vector<CorrectiveDef> correctives;
  /// Where the definition came from, for error messages (`rig.json`); not saved.
  std::string source;
};

}  // namespace exo::rig
