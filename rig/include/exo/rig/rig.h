// exo/rig/rig.h — the exo-muscular rig at run time: skeleton → lattices → skin (Chadwick, Haumann
// and Parent 1989, "Layered construction for deformable animated characters").
//
// A Rig is bound once, to the rest pose, by the offline builder (exo/rig/offline/rig_build.h) and
// is immutable afterwards: any number of RigInstances on any number of threads read it. An
// instance owns only its pose, its simulation state and its buffers; evaluating a frame allocates
// nothing.
//
// The frame, stage by stage (each stage a job over spans, see exo/core/job.h):
//
//  1. Pose. locals → world_from_joint (LocalToModelJob) → per joint the skinning matrix
//     world_from_bind = world_from_joint · joint_from_bind (the character's own skin) and the rest
//     delta D_j = world_from_joint · rest_joint_from_world, the rigid-or-not motion of joint j's
//     bone from the rest pose (identity at rest). Drivers: per driver the joint angle it measures
//     (bend, swing or twist of the joint's rotation relative to its rest rotation) through its
//     curve, d = f(angle).
//  2. Control points (RigControlPointJob, per point k of every layer):
//       T_k = blend of the rigid parts of D_j over the point's attachments (j, a_kj), as dual
//             quaternions (ScLERP for two bones), so each point turns rigidly;
//       q_k = T_k P̄_k;
//       q_k ← C_k(q_k): the chain correction. With strength c_k, the point is moved so that its
//             distance to the posed segments of the bones it is attached to equals its rest distance
//             ρ̄_k (for each bone segment s the point at rest distance on the ray from its closest
//             point, blended smoothly between segments by their distances). A blend of rotations
//             alone pulls points on the inner side of a bend towards the bones (collapse) and
//             pushes points on the outer side away (bulge); keeping each control point's distance
//             to the bones removes both. It is the identity at rest and commutes with any rigid
//             motion of the whole skeleton;
//       P_k = q_k + R(T_k) (μ_k + γ_k) + e_k, with μ_k = Σ_m value_m · d_m · basis_mk the muscles
//             (offsets in the rest frame, carried by the point's rotation), γ_k the pose-space
//             corrective and e_k the secondary-motion offset (spring–damper state of the instance).
//  3. Layers: each layer's bound table maps its control points to the skin vertices it reaches
//     (FFD: core::FfdJob; Catmull-Clark cage: core::CageJob, W = B·S; polyline: core::PolylineJob),
//     writing either straight into the output (vertices only this layer reaches, with weight 1) or
//     into the instance's layer buffer (vertices shared with other layers or with the skin).
//  4. Skin: LBS or DQS with the character's own weights for the vertices not fully covered.
//  5. Blend: x_v = Σ_l β_lv x_lv + (1 − Σ_l β_lv) x_skin,v — a partition of unity over the layers
//     reaching v (β smooth, C¹, falling to 0 at each layer's border) and the skin.
//  6. Contact and volume at bends (RigContact): the two sides of a bent joint press flat against
//     each other instead of interpenetrating, and the region keeps its rest volume.
//  7. Normals: the cofactor of the lattice Jacobian for FFD layers, the polyline's rotation for
//     polylines, area-weighted normals of the deformed one-ring for cages; blended with the same β
//     and renormalised.
//
// Frames: positions are world space (glTF's: right-handed, +Y up, metres). "Rest" quantities are
// the world-space rest pose of the character.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "exo/core/cage.h"
#include "exo/core/ffd.h"
#include "exo/core/job.h"
#include "exo/core/mesh.h"
#include "exo/core/parallel.h"
#include "exo/core/polyline.h"
#include "exo/core/table.h"
#include "exo/rig/animation.h"
#include "exo/rig/skeleton.h"
#include "exo/rig/skinning.h"

namespace exo::rig {

// -------------------------------------------------------------------------------------------------
// Drivers

/// A monotone piecewise cubic y = f(x) through keys (Fritsch–Carlson slopes, so it never
/// overshoots between keys), constant beyond the first and last keys.
struct DriverCurve {
  core::Table<float> x;      ///< #K ≥ 1 strictly increasing key positions (radians)
  core::Table<float> y;      ///< #K values
  core::Table<float> slope;  ///< #K slopes dy/dx (computed by ComputeSlopes)

  /// Fritsch–Carlson monotone slopes from x and y.
  void ComputeSlopes();
  float Evaluate(float v) const;
  bool IsValid(std::string* error) const;
};

/// What a driver measures of its joint's rotation relative to the rest rotation, q = q̄⁻¹ q_local,
/// split as swing · twist about the joint's bone axis a (joint-local).
enum class DriverMeasure : std::uint8_t {
  kBend,   ///< the swing angle, in [0, π]: how far the bone turned off its rest direction
  kSwing,  ///< the signed swing angle about `axis` (the component of log(swing) along it)
  kTwist,  ///< the signed twist angle about the bone axis
};
const char* ToString(DriverMeasure m);  ///< "bend", "swing", "twist"

struct Driver {
  std::int32_t joint = 0;                       ///< skeleton joint whose rotation is measured
  DriverMeasure measure = DriverMeasure::kBend;
  Eigen::Vector3f bone_axis = Eigen::Vector3f::UnitY();  ///< joint-local unit bone direction (twist axis)
  Eigen::Vector3f axis = Eigen::Vector3f::UnitX();       ///< joint-local unit axis of kSwing
  DriverCurve curve;                            ///< angle (radians) → drive
};

/// The angle a driver measures for a joint-local rotation relative to rest (q̄⁻¹ q).
float DriverAngle(const Driver& driver, const Eigen::Quaternionf& rotation_from_rest);

// -------------------------------------------------------------------------------------------------
// The rig

enum class LayerKind : std::uint8_t {
  kLattice,      ///< an FFD lattice (bone lattice or joint lattice), bound once
  kCage,         ///< a Catmull-Clark cage bound with mean value coordinates, W = B·S
  kPolyline,     ///< a chain of bones as a polyline (tails, spines, tentacles)
  kTravelling,   ///< an FFD lattice moving through the skin, re-bound every frame
};
const char* ToString(LayerKind k);

/// A bone as the rig sees it: a joint and the rest segment its skin hangs from.
struct RigBone {
  std::int32_t joint = 0;                               ///< skeleton joint (its rest delta moves the bone)
  Eigen::Vector3f rest_head = Eigen::Vector3f::Zero();  ///< segment start, rest world
  Eigen::Vector3f rest_tail = Eigen::Vector3f::Zero();  ///< segment end, rest world
};

/// One muscle channel of a layer: value · drive · basis, the basis one offset per control point of
/// the layer (rest frame, carried by the point's rotation).
struct RigMuscle {
  std::string name;              ///< "bicep", "creasing", ... (docs/rig.md)
  float value = 0.0f;
  std::int32_t driver = -1;      ///< index into Rig::drivers, or -1 for a constant drive of 1
  std::uint32_t basis_offset = 0;  ///< first of the layer's #points offsets in Rig::muscle_basis
};

/// The fixed internal time step of secondary motion, seconds. Frames advance by whole steps and
/// carry the remainder, so 30 and 60 fps visit the same simulation states.
inline constexpr double kRigSecondaryStep = 1.0 / 240.0;

/// A layer's spring–damper secondary motion (off when frequency is 0): per control point, the
/// offset e = P − P_driven obeys ë = −ω² e − 2ζω ė − a_driven, stepped exactly over kRigSecondaryStep
/// (the damped oscillator's closed-form solution with the driven acceleration held constant over
/// the step), so it is stable for any stiffness.
struct RigSecondary {
  float frequency = 0.0f;      ///< natural frequency f in Hz (ω = 2πf); 0: off
  float damping_ratio = 1.0f;  ///< ζ (1: critically damped)
  /// The step's transition [e; ė](h) = Φ [e; ė](0) of the free oscillator, row-major (set by
  /// SetSecondary), and 1/ω².
  float phi[4] = {1, 0, 0, 1};
  float inv_omega2 = 0.0f;
  bool enabled() const { return frequency > 0.0f; }
};
/// Fills `phi` and `inv_omega2` of a secondary-motion setting from its frequency and damping ratio
/// (underdamped, critically damped and overdamped closed forms).
RigSecondary MakeSecondary(float frequency, float damping_ratio);

struct RigLayer {
  std::string name;
  LayerKind kind = LayerKind::kLattice;
  std::uint32_t point_begin = 0, point_end = 0;    ///< control points [begin, end) of Rig's point arrays
  std::uint32_t muscle_begin = 0, muscle_end = 0;  ///< channels in Rig::muscles
  RigSecondary secondary;
  /// The layer's bound table (one of them, by kind). Shared so that a rig rebuilt after a
  /// parameter edit reuses the bindings it did not change.
  std::shared_ptr<const core::FfdBinding> ffd;        ///< kLattice (and kTravelling's rest lattice)
  std::shared_ptr<const core::CageTable> cage;        ///< kCage
  std::shared_ptr<const core::PolylineBinding> polyline;  ///< kPolyline
  /// kTravelling: the joint whose motion carries the lattice.
  std::int32_t carrier = -1;
  /// kTravelling: the lattice in the carrier joint's frame at rest (world = world_from_joint ·
  /// carrier_from_lattice applied to the rest lattice's origin and axes).
  Eigen::Matrix4f carrier_from_lattice = Eigen::Matrix4f::Identity();
  /// Where the table writes. FFD tables carry it in their `order`: evaluation slot i writes entry
  /// order[i] of the instance's combined buffer (a vertex < #V directly, or #V + a layer slot).
  /// Cage and polyline tables write their rows to combined entries [output_offset, + rows).
  std::uint32_t output_offset = 0;

  /// Bytes of the layer's bound table: every array of its FFD, cage or polyline binding (what
  /// Rig::bytes(), the bind summary and `exo rig info` count for the layer).
  std::size_t table_bytes() const;

  RigLayer() = default;
  /// A copy shares the bound tables, except those of a loaded rig (held in its storage, not owned
  /// by the pointer): those are copied, so a copy outlives the rig it was copied from.
  RigLayer(const RigLayer& o);
  RigLayer& operator=(const RigLayer& o);
  RigLayer(RigLayer&&) noexcept = default;
  RigLayer& operator=(RigLayer&&) noexcept = default;
};

/// Which vertices of the rig belong to which glTF primitive (for writing meshes back out).
struct RigPrimitive {
  std::string name;                  ///< "<instance>_p<k>", as exo pose names OBJ groups
  std::int32_t instance = 0, primitive = 0;
  std::uint32_t first_vertex = 0, vertex_count = 0;
  std::uint32_t first_triangle = 0, triangle_count = 0;
};

/// Per vertex blend entries (CSR over the vertices no single layer writes directly):
/// x_v = Σ β · layer[slot] + (1 − Σβ) · skin[skin_slot].
struct RigBlendTable {
  core::Table<std::uint32_t> vertices;  ///< #B vertices blended (the others are written directly)
  core::Table<std::uint32_t> offsets;   ///< #B+1 into slots/weights
  core::Table<std::uint32_t> slots;     ///< layer buffer slots (0-based within the layer buffer)
  core::Table<float> weights;           ///< β, Σ ≤ 1 per vertex
  core::Table<std::int32_t> skin_slot;  ///< #B: entry of the skin buffer, or -1 when Σβ = 1
};

/// Contact and volume at a joint lattice's bend (after the blend, on the final skin). The joint's
/// region is split at rest by the plane through the joint across the lattice's axis into a parent
/// side and a child side. Posed, the plane is the bisector of the two bones (normal n = d̂_p + d̂_c
/// normalised), and:
///  - contact: a vertex of the inner half of the bend (gate g_v: how much its direction from its
///    bone faces the inside of the bend, times a ramp of the bend angle that is 0 at rest) that has
///    crossed the plane into the other side's half-space is pulled back to it, `gap` short of it
///    (or to where it was at rest, for skin already across it at rest: a bent rest pose), so the
///    two sides press flat against each other instead of passing through (the crease); the bend
///    is measured from the rest angle, so contact is off at rest;
///  - volume: the region's cone volume from the joint, V = Σ_t det(x_a − J, x_b − J, x_c − J)/6 over
///    its triangles (which changes exactly as the region's volume does when its borders ride their
///    bones), is brought back to its rest value by one Newton step along the field
///    b_v = bulge_v (1 − h_v) r̂_v: away from the vertex's bone segment (r̂_v), a smooth bump over
///    the region (bulge_v), nowhere a vertex is held in contact (h_v, how far the contact holds
///    it): x_v += α b_v, α = (V̄ − V)/∇V·b, or, with a volume tolerance τ, the smooth part of the
///    deficit beyond τ (volume_tolerance). It also restores what a twist takes.
/// Both are the identity at the rest pose and commute with rigid motions of the skeleton.
struct RigContact {
  std::uint32_t layer = 0;                 ///< the joint lattice it belongs to
  std::uint16_t parent_bone = 0, child_bone = 0;  ///< Rig::bones meeting at the joint
  bool contact = true, preserve_volume = true;
  float gap = 0.0f;                        ///< distance kept from the plane, world units
  float rest_volume = 0.0f;                ///< V̄, cone volume of the region at rest
  /// τ: how far (relative to |V̄|) the region's volume may drift before the step takes it back:
  /// the step restores the part f(d) = d − τ tanh(d/τ) of the relative deficit d = (V̄ − V)/|V̄|,
  /// so |V − V̄| ≤ τ|V̄| always, small bends (|d| ≪ τ) are barely touched, and f is smooth in the
  /// pose; 0: the rest volume exactly.
  float volume_tolerance = 0.0f;
  float rest_area = 0.0f;                  ///< area of the region's triangles at rest
  float rest_radius = 0.0f;                ///< largest distance of a region vertex from the rest joint
  core::Table<std::uint32_t> vertices;     ///< #C skin vertices of the region
  core::Table<std::int8_t> side;           ///< #C −1 parent side, +1 child side, 0 on the plane
  core::Table<float> bulge;                ///< #C bulge_v ≥ 0 (0 at the region's border)
  core::Table<float> rest_offset;          ///< #C signed distance to the rest bisector plane
  float rest_bend = 0.0f;                  ///< angle between the two bones at rest (radians)
  /// #T·3 local indices into `vertices`: the surface the volume is measured on, the region's own
  /// triangles or, for a large region, a simplified copy of them with the same border (whose cone
  /// volume follows the full one's to a few 1e-3 of it, bent 135° or twisted half a turn).
  core::Table<std::uint32_t> triangles;
};

/// The radial basis of a corrective set: φ(r) of the distance between pose features.
enum class RbfKernel : std::uint8_t {
  kLinear,    ///< φ(r) = r, polyharmonic of order 1 (the default)
  kCubic,     ///< φ(r) = r³, polyharmonic of order 3
  kGaussian,  ///< φ(r) = exp(−(r/σ)²), σ = RigCorrective::radius
};
const char* ToString(RbfKernel k);  ///< "linear", "cubic", "gaussian"

/// A pose-space corrective set (Lewis, Cordner and Fong 2000): offsets γ_k of one layer's control
/// points (rest frame) interpolated over pose features q = [log(R̄_j⁻¹ R_j)] of its joints (3 per
/// joint, the local rotation relative to the rest one as a rotation vector) by radial basis
/// functions plus a linear polynomial, solved offline so that it reproduces each example:
///   γ_k(q) = Σ_e w_ek φ(‖q − q_e‖) + c_0k + Σ_i q_i c_ik.
/// Several sets add up.
struct RigCorrective {
  std::uint32_t layer = 0;                  ///< Rig::layers index; its points get the offsets
  core::Table<std::int32_t> joints;         ///< #F skeleton joints of the features
  RbfKernel kernel = RbfKernel::kLinear;
  float radius = 1.0f;                      ///< σ of kGaussian
  core::Table<float> centers;               ///< #E·3F example features q_e
  core::Table<core::Vec3f> weights;         ///< #E·#points w_ek (example-major)
  core::Table<core::Vec3f> linear;          ///< (1 + 3F)·#points c_ik (term-major)
  std::size_t example_count() const { return joints.empty() ? 0 : centers.size() / (3 * joints.size()); }
};

/// The rotation vector log(q) (angle · axis, the shorter way round).
Eigen::Vector3f RotationLog(const Eigen::Quaternionf& q);

/// What the offline builder keeps of a build so that the next one rebinds only the layers whose
/// binding inputs changed (exo/rig/offline/rig_build.h, RigBuildOptions::previous). Opaque here.
struct RigBuildCache;

/// The immutable, shareable rig. Build it with exo/rig/offline/rig_build.h (or load a compiled one).
struct Rig {
  Skeleton skeleton;                                 ///< the character's joints (parents first)
  core::Table<Eigen::Matrix4f> rest_world_from_joint;  ///< #J at the rest pose
  core::Table<Eigen::Matrix4f> rest_joint_from_world;  ///< #J inverses

  // The skin: every deformed vertex of the character, in one array (primitives concatenated).
  std::size_t vertex_count = 0;                      ///< #V
  core::Table<core::Vec3f> rest_positions;           ///< #V rest world positions (the bound mesh)
  core::Table<core::Vec3f> rest_normals;             ///< #V, or empty
  core::Table<std::uint32_t> triangles;              ///< #F·3 vertex indices
  core::Table<RigPrimitive> primitives;              ///< the primitives the vertices came from
  // The character's own skinning, for the vertices the layers do not fully cover (#S of them, in
  // the order of skin_vertices; the matrices are world_from_bind of `skin_joints`).
  std::int32_t influences = 4;                       ///< K, 1..8
  core::Table<std::int32_t> skin_joints;             ///< #M skinning matrix → skeleton joint
  core::Table<Eigen::Matrix4f> joint_from_bind;      ///< #M inverse bind matrices
  core::Table<std::uint32_t> skin_vertices;          ///< #S vertices skinned
  /// The first skin_direct_count of skin_vertices no layer reaches: skinned straight into the
  /// output. The others (#S − direct, reached by layers with Σβ < 1) go to the instance's skin
  /// buffer, which the blend reads (RigBlendTable::skin_slot indexes that buffer).
  std::size_t skin_direct_count = 0;
  core::Table<core::Vec3f> skin_bind_positions;      ///< #S bind positions (the mesh's own frame)
  core::Table<core::Vec3f> skin_bind_normals;        ///< #S, or empty
  core::Table<std::uint16_t> skin_indices;           ///< #S·K indices into skinning matrices
  core::Table<float> skin_weights;                   ///< #S·K
  SkinningMethod skinning = SkinningMethod::kLinear;

  // Drivers and bones.
  core::Table<Driver> drivers;
  core::Table<RigBone> bones;

  // Control points of all layers (structure of arrays, #K in all).
  core::Table<core::Vec3f> point_rest;               ///< #K P̄_k, rest world
  core::Table<std::uint32_t> attach_offsets;         ///< #K+1 into attach_bone / attach_weight
  core::Table<std::uint16_t> attach_bone;            ///< bones (Rig::bones) of each point
  core::Table<float> attach_weight;                  ///< a_kj, Σ = 1 per point
  core::Table<float> point_correction;               ///< #K chain correction strength c_k in [0, 1]
  core::Table<float> point_rest_distance;            ///< #K ρ̄_k, rest distance to the attached bones
  core::Table<RigMuscle> muscles;
  core::Table<core::Vec3f> muscle_basis;             ///< Σ_m #points of the muscle's layer

  core::Table<RigLayer> layers;
  std::size_t layer_buffer_size = 0;                 ///< slots of RigInstance's layer buffer
  RigBlendTable blend;
  core::Table<RigContact> contacts;                 ///< per joint lattice with contact or volume on
  core::Table<RigCorrective> correctives;           ///< pose-space corrective sets (evaluated in the pose stage)
  /// #V + layer_buffer_size rest normals at each entry of the combined buffer (what FFD layers
  /// transform by their Jacobian's cofactor), or empty when the skin has no normals.
  core::Table<core::Vec3f> rest_normal_buffer;
  /// Vertices whose normals are recomputed from the deformed one-ring (those cages or polylines
  /// reach), and for each of them its triangles (CSR).
  core::Table<std::uint32_t> recompute_vertices;
  core::Table<std::uint32_t> recompute_offsets;     ///< #R+1
  core::Table<std::uint32_t> recompute_triangles;   ///< triangle indices

  /// A loaded rig's block (exo/rig/rig_asset.h): one allocation holding every table above, which
  /// view it; empty for a rig that was built (its tables own their elements). Moving the rig
  /// moves it along; copying a rig copies the tables (the copy owns them).
  core::TableStorage storage;

  /// Set by BuildRig (null for a loaded rig, never saved): each layer's binding inputs, β and
  /// table, which a later BuildRig with this rig as `previous` reuses.
  std::shared_ptr<const RigBuildCache> build_cache;

  std::size_t point_count() const { return point_rest.size(); }
  /// Full consistency check (sizes, indices in range, finite values): after building or loading,
  /// not per frame.
  bool IsValid(std::string* error) const;
  /// Bytes held by every table (the memory an engine pays per character, shared by instances).
  std::size_t bytes() const;
};

// -------------------------------------------------------------------------------------------------
// Per-instance state and the frame

/// What one character instance owns: its pose, its simulation state, its buffers. Allocate once
/// with Resize(rig); evaluation then allocates nothing.
struct RigInstance {
  std::vector<Transform> locals;                    ///< #J parent_from_joint (the caller poses these)
  std::vector<Eigen::Matrix4f> world_from_joint;    ///< #J
  std::vector<Eigen::Matrix4f> skin_matrices;       ///< #M world_from_bind
  std::vector<DualQuatJoint> skin_dual_quats;       ///< #M (DQS skinning)
  std::vector<Eigen::Matrix4f> deltas;              ///< #bones D_j of each rig bone
  std::vector<DualQuatJoint> delta_dual_quats;      ///< #bones
  std::vector<float> drives;                        ///< #drivers d = f(angle)
  /// #K pose-space corrective offsets γ_k of this frame (rest frame). A rig with corrective sets
  /// writes them in the pose stage; without, they are the caller's (empty: none).
  std::vector<core::Vec3f> correctives;
  std::vector<float> corrective_features;           ///< max 3F over the corrective sets (scratch)
  std::vector<float> corrective_phi;                ///< max #E over the corrective sets (scratch)
  std::vector<core::Vec3f> points;                  ///< #K posed control points
  std::vector<core::Vec3f> driven_points;           ///< #K points before secondary motion
  std::vector<core::Vec3f> velocity;                ///< #K secondary-motion offset velocities
  std::vector<core::Vec3f> offset;                  ///< #K secondary-motion offsets e_k
  std::vector<core::Vec3f> previous_driven;         ///< #K driven points of the last step
  std::vector<core::Vec3f> previous_velocity;       ///< #K driven velocities of the last step
  std::vector<core::Vec3f> frame_points;            ///< #K scratch: this frame's driven points
  std::vector<core::Vec3f> frame_start;             ///< #K scratch: the last step's driven points
  double time_carry = 0.0;                          ///< simulated time not yet stepped
  bool has_history = false;
  /// The combined output buffer: #V vertex positions (the result) then layer_buffer_size slots
  /// of layer results to blend.
  std::vector<core::Vec3f> buffer;
  std::vector<core::Vec3f> normal_buffer;           ///< the same for normals (empty: normals off)
  std::vector<core::Vec3f> skin_positions;          ///< #S − skin_direct_count
  std::vector<core::Vec3f> skin_normals;            ///< the same (empty: normals off)

  /// The result: #V world positions and unit normals.
  std::span<const core::Vec3f> positions() const { return {buffer.data(), vertex_count_}; }
  std::span<const core::Vec3f> normals() const {
    return normal_buffer.empty() ? std::span<const core::Vec3f>() : std::span<const core::Vec3f>(normal_buffer.data(), vertex_count_);
  }
  std::size_t vertex_count_ = 0;
  std::vector<Eigen::Quaternionf> segment_rotations;  ///< Σ polyline segments
  std::vector<core::FfdBinding> travelling;         ///< per travelling layer, re-bound per frame
  std::vector<std::uint32_t> travelling_vertices;   ///< #V scratch: vertices inside a travelling lattice
  std::vector<core::Vec3f> travelling_positions;    ///< #V scratch
  std::vector<core::Vec3f> travelling_normals;      ///< #V scratch
  /// Normal recompute (empty: normals off): the triangles of Rig::recompute_triangles once each,
  /// for each entry of recompute_triangles its index among them, and their scratch normals.
  std::vector<std::uint32_t> recompute_faces;
  std::vector<std::uint32_t> recompute_face_of;
  std::vector<core::Vec3f> face_normals;
  std::vector<core::Vec3f> contact_scratch;         ///< max #C over contacts: bulge field b_v
  std::vector<core::Vec3f> contact_positions;       ///< max #C over contacts: x_v − J, gathered

  void Resize(const Rig& rig, bool with_normals = true);
  /// Sets locals to the rest pose.
  void SetRest(const Rig& rig);
  /// Drops the secondary-motion state: the next frame starts at the driven shape, at rest.
  void ResetSimulation();
};

/// Evaluates one frame of an instance: pose → control points → secondary motion → layers → skin →
/// blend → normals. `dt` is the time since the previous frame: secondary motion takes the whole
/// internal steps it covers, the driven points interpolated linearly from the previous frame's
/// (dt ≤ 0, or the first frame after ResetSimulation, starts at the driven shape). Returns false
/// (nothing written) when the instance was not sized for this rig.
bool EvaluateRig(const Rig& rig, RigInstance& instance, double dt, core::TaskRunner& runner);

/// The stages of EvaluateRig, for callers that drive the simulation at its own step (bakes step the
/// animation at every kRigSecondaryStep, so any frame rate visits the same states):
/// 1. the pose of instance.locals and the driven control points (into driven_points);
bool PoseRigPoints(const Rig& rig, RigInstance& instance, core::TaskRunner& runner);
///    (the rig's corrective sets, when it has any, are evaluated first: EvaluateRigCorrectives);
/// 2. one kRigSecondaryStep of secondary motion towards the current driven_points (the first step
///    after a reset starts at them), writing points = driven + offset;
void StepRigSecondary(const Rig& rig, RigInstance& instance);
/// 2'. no simulation: points = driven_points;
void SkipRigSecondary(const Rig& rig, RigInstance& instance);
/// 3. layers, skin, blend and normals from instance.points.
bool DeformRigSkin(const Rig& rig, RigInstance& instance, core::TaskRunner& runner);

/// The corrective sets at instance.locals into instance.correctives (zero where no set reaches);
/// nothing when the rig has none. PoseRigPoints runs it.
void EvaluateRigCorrectives(const Rig& rig, RigInstance& instance);

/// The contact and volume stage (RigContact), on the blended skin in instance.buffer (and its
/// normals); DeformRigSkin runs it after the blend.
void ApplyRigContacts(const Rig& rig, RigInstance& instance);

/// The control point stage alone (per point, sliceable), for engines that schedule stages
/// themselves; EvaluateRig runs it.
struct RigControlPointJob {
  const Rig* rig = nullptr;
  std::span<const Eigen::Matrix4f> deltas;          ///< #bones
  std::span<const DualQuatJoint> delta_dual_quats;  ///< #bones
  std::span<const float> drives;                    ///< #drivers
  /// Empty, or #K pose-space corrective offsets γ_k (rest frame, carried like the muscles).
  std::span<const core::Vec3f> correctives;
  std::span<core::Vec3f> out_points;                ///< #K driven control points
  /// Empty, or #K: the linear map R_k that carries point k's offsets (muscles, correctives) at this
  /// pose — ∂P_k/∂γ_k, what fitting needs.
  std::span<Eigen::Matrix3f> out_linear;
  std::size_t begin = 0, end = core::kJobEnd;

  bool Validate(const char** reason = nullptr) const;
  bool Run() const;
  std::size_t size() const { return rig ? rig->point_count() : 0; }
  RigControlPointJob Slice(std::size_t b, std::size_t e) const { return core::SliceOf(*this, b, e); }
};

/// The blend stage (per blended vertex, sliceable).
struct RigBlendJob {
  const Rig* rig = nullptr;
  std::span<core::Vec3f> buffer;                 ///< #V + layer_buffer_size (the instance's)
  std::span<const core::Vec3f> skin_positions;   ///< #S − skin_direct_count (the instance's skin buffer)
  std::span<core::Vec3f> normal_buffer;          ///< empty, or #V + layer_buffer_size
  std::span<const core::Vec3f> skin_normals;     ///< empty, or like skin_positions
  std::size_t begin = 0, end = core::kJobEnd;

  bool Validate(const char** reason = nullptr) const;
  bool Run() const;
  std::size_t size() const { return rig ? rig->blend.vertices.size() : 0; }
  RigBlendJob Slice(std::size_t b, std::size_t e) const { return core::SliceOf(*this, b, e); }
};

}  // namespace exo::rig
