#include "exo/rig/rig.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace exo::rig {

using core::Vec3f;

// -------------------------------------------------------------------------------------------------
// Drivers

void DriverCurve::ComputeSlopes() {
  const std::size_t n = x.size();
  slope.assign(n, 0.0f);
  if (n < 2) return;
  std::vector<float> secant(n - 1);
  for (std::size_t i = 0; i + 1 < n; ++i) secant[i] = (y[i + 1] - y[i]) / (x[i + 1] - x[i]);
  slope[0] = secant[0];
  slope[n - 1] = secant[n - 2];
  // Fritsch–Carlson (as PCHIP): zero at local extrema, else a weighted harmonic mean of the two
  // secants, which keeps the interpolant monotone on every interval.
  for (std::size_t i = 1; i + 1 < n; ++i) {
    const float m0 = secant[i - 1], m1 = secant[i];
    if (m0 * m1 <= 0.0f) continue;
    const float h0 = x[i] - x[i - 1], h1 = x[i + 1] - x[i];
    const float w0 = 2.0f * h1 + h0, w1 = h1 + 2.0f * h0;
    slope[i] = (w0 + w1) / (w0 / m0 + w1 / m1);
  }
}

float DriverCurve::Evaluate(float v) const {
  const std::size_t n = x.size();
  if (n == 0) return 0.0f;
  if (!(v > x.front())) return y.front();  // also NaN
  if (v >= x.back()) return y.back();
  const std::size_t i = static_cast<std::size_t>(std::upper_bound(x.begin(), x.end(), v) - x.begin()) - 1;
  const float h = x[i + 1] - x[i], s = (v - x[i]) / h;
  const float s2 = s * s, s3 = s2 * s;
  return (2 * s3 - 3 * s2 + 1) * y[i] + (s3 - 2 * s2 + s) * h * slope[i] + (-2 * s3 + 3 * s2) * y[i + 1] +
         (s3 - s2) * h * slope[i + 1];
}

bool DriverCurve::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (x.empty()) return fail("a curve needs at least one key");
  if (y.size() != x.size() || slope.size() != x.size()) return fail("curve keys, values and slopes differ in count");
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i]) || !std::isfinite(slope[i])) return fail("curve values must be finite");
    if (i > 0 && !(x[i] > x[i - 1])) return fail("curve key positions must increase");
  }
  return true;
}

const char* ToString(DriverMeasure m) {
  switch (m) {
    case DriverMeasure::kBend: return "bend";
    case DriverMeasure::kSwing: return "swing";
    case DriverMeasure::kTwist: return "twist";
  }
  return "?";
}

const char* ToString(LayerKind k) {
  switch (k) {
    case LayerKind::kLattice: return "lattice";
    case LayerKind::kCage: return "cage";
    case LayerKind::kPolyline: return "polyline";
    case LayerKind::kTravelling: return "travelling";
  }
  return "?";
}

const char* ToString(RbfKernel k) {
  switch (k) {
    case RbfKernel::kLinear: return "linear";
    case RbfKernel::kCubic: return "cubic";
    case RbfKernel::kGaussian: return "gaussian";
  }
  return "?";
}

Eigen::Vector3f RotationLog(const Eigen::Quaternionf& rotation) {
  Eigen::Quaternionf q = rotation;
  if (q.w() < 0.0f) q.coeffs() = -q.coeffs();  // the shorter way round
  const Vec3f v = q.vec();
  const float n = v.norm();
  return n > 0.0f ? Vec3f((2.0f * std::atan2(n, q.w()) / n) * v) : Vec3f(2.0f * v);
}

float DriverAngle(const Driver& driver, const Eigen::Quaternionf& rotation) {
  Eigen::Quaternionf q = rotation;
  if (q.w() < 0.0f) q.coeffs() = -q.coeffs();  // the shorter way round
  const Eigen::Vector3f a = driver.bone_axis;
  // Swing–twist about the bone axis: twist = the rotation's projection on the axis, q = swing · twist.
  const float along = q.vec().dot(a);
  Eigen::Quaternionf twist(q.w(), along * a.x(), along * a.y(), along * a.z());
  const float tn = twist.norm();
  if (tn > 1e-12f) twist.coeffs() /= tn;
  else twist = Eigen::Quaternionf::Identity();  // a half-turn swing: no defined twist
  switch (driver.measure) {
    case DriverMeasure::kTwist: {
      float angle = 2.0f * std::atan2(twist.vec().dot(a), twist.w());
      if (angle > std::numbers::pi_v<float>) angle -= 2.0f * std::numbers::pi_v<float>;
      if (angle < -std::numbers::pi_v<float>) angle += 2.0f * std::numbers::pi_v<float>;
      return angle;
    }
    case DriverMeasure::kBend:
    case DriverMeasure::kSwing: {
      Eigen::Quaternionf swing = q * twist.conjugate();
      if (swing.w() < 0.0f) swing.coeffs() = -swing.coeffs();
      const float s = swing.vec().norm();
      const float angle = 2.0f * std::atan2(s, swing.w());
      if (driver.measure == DriverMeasure::kBend) return angle;
      return s > 1e-12f ? angle * swing.vec().dot(driver.axis) / s : 0.0f;
    }
  }
  return 0.0f;
}

namespace {
// A table pointer that owns nothing (a loaded rig's, in its storage) becomes an owned copy.
template <class T>
void OwnTable(std::shared_ptr<const T>& p) {
  if (p && p.use_count() == 0) p = std::make_shared<const T>(*p);
}
}  // namespace

RigLayer::RigLayer(const RigLayer& o)
    : name(o.name), kind(o.kind), point_begin(o.point_begin), point_end(o.point_end), muscle_begin(o.muscle_begin),
      muscle_end(o.muscle_end), secondary(o.secondary), ffd(o.ffd), cage(o.cage), polyline(o.polyline), carrier(o.carrier),
      carrier_from_lattice(o.carrier_from_lattice), output_offset(o.output_offset) {
  OwnTable(ffd);
  OwnTable(cage);
  OwnTable(polyline);
}

RigLayer& RigLayer::operator=(const RigLayer& o) {
  if (this != &o) {
    RigLayer copy(o);
    *this = std::move(copy);
  }
  return *this;
}

RigSecondary MakeSecondary(float frequency, float damping_ratio) {
  RigSecondary s;
  s.frequency = frequency;
  s.damping_ratio = damping_ratio;
  if (!(frequency > 0.0f)) return s;
  const double h = kRigSecondaryStep, w = 2.0 * std::numbers::pi * frequency, z = damping_ratio;
  double p00, p01, p10, p11;
  if (z < 1.0 - 1e-9) {
    const double wd = w * std::sqrt(1.0 - z * z), e = std::exp(-z * w * h);
    const double c = std::cos(wd * h), sn = std::sin(wd * h);
    p00 = e * (c + z * w / wd * sn);
    p01 = e * sn / wd;
    p10 = -e * w * w / wd * sn;
    p11 = e * (c - z * w / wd * sn);
  } else if (z > 1.0 + 1e-9) {
    const double r = std::sqrt(z * z - 1.0);
    const double r1 = -w * (z - r), r2 = -w * (z + r);
    const double e1 = std::exp(r1 * h), e2 = std::exp(r2 * h), d = r1 - r2;
    // y = C1 e^{r1 t} + C2 e^{r2 t}, C1 = (v0 − r2 y0)/d, C2 = (r1 y0 − v0)/d.
    p00 = (-r2 * e1 + r1 * e2) / d;
    p01 = (e1 - e2) / d;
    p10 = (-r2 * r1 * e1 + r1 * r2 * e2) / d;
    p11 = (r1 * e1 - r2 * e2) / d;
  } else {
    const double e = std::exp(-w * h);
    p00 = e * (1.0 + w * h);
    p01 = e * h;
    p10 = -e * w * w * h;
    p11 = e * (1.0 - w * h);
  }
  s.phi[0] = static_cast<float>(p00);
  s.phi[1] = static_cast<float>(p01);
  s.phi[2] = static_cast<float>(p10);
  s.phi[3] = static_cast<float>(p11);
  s.inv_omega2 = static_cast<float>(1.0 / (w * w));
  return s;
}

// -------------------------------------------------------------------------------------------------
// The rig's tables

bool Rig::IsValid(std::string* error) const {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  std::string why;
  if (!skeleton.IsValid(&why)) return fail("skeleton: " + why);
  const std::size_t J = static_cast<std::size_t>(skeleton.joint_count()), V = vertex_count;
  if (rest_world_from_joint.size() != J || rest_joint_from_world.size() != J) return fail("rest transforms: one per joint");
  if (rest_positions.size() != V) return fail("rest positions: one per vertex");
  if (!rest_normals.empty() && rest_normals.size() != V) return fail("rest normals: one per vertex or none");
  if (triangles.size() % 3 != 0) return fail("triangles: a multiple of 3 indices");
  for (std::uint32_t t : triangles)
    if (t >= V) return fail("triangles: vertex index out of range");
  if (influences < 1 || influences > 8) return fail("influences must be 1..8");
  if (skin_joints.size() != joint_from_bind.size()) return fail("skin joints and inverse bind matrices differ in count");
  for (std::int32_t j : skin_joints)
    if (j < 0 || static_cast<std::size_t>(j) >= J) return fail("skin joints: joint out of range");
  const std::size_t S = skin_vertices.size(), K = static_cast<std::size_t>(influences);
  if (skin_bind_positions.size() != S || skin_indices.size() != S * K || skin_weights.size() != S * K)
    return fail("skin arrays disagree with the skinned vertex count");
  if (!skin_bind_normals.empty() && skin_bind_normals.size() != S) return fail("skin normals: one per skinned vertex or none");
  for (std::uint32_t v : skin_vertices)
    if (v >= V) return fail("skin vertices: index out of range");
  if (skin_direct_count > S) return fail("skin: more direct vertices than skinned ones");
  if (S > 0 && skin_joints.empty()) return fail("skinned vertices but no skinning matrices");
  for (std::uint16_t m : skin_indices)
    if (m >= skin_joints.size()) return fail("skin indices: matrix out of range");
  for (const Driver& d : drivers) {
    if (d.joint < 0 || static_cast<std::size_t>(d.joint) >= J) return fail("drivers: joint out of range");
    if (!d.curve.IsValid(&why)) return fail("drivers: " + why);
  }
  for (const RigBone& b : bones)
    if (b.joint < 0 || static_cast<std::size_t>(b.joint) >= J) return fail("bones: joint out of range");
  const std::size_t P = point_rest.size();
  if (attach_offsets.size() != P + 1 || attach_offsets.front() != 0) return fail("attachments: #points + 1 offsets from 0");
  for (std::size_t k = 0; k < P; ++k) {
    if (attach_offsets[k + 1] <= attach_offsets[k]) return fail("attachments: every control point needs a bone");
    if (!point_rest[k].allFinite()) return fail("control points must be finite");
  }
  if (attach_bone.size() != attach_offsets.back() || attach_weight.size() != attach_bone.size() ||
      point_rest_distance.size() != attach_bone.size())
    return fail("attachment arrays differ in length");
  for (std::uint16_t b : attach_bone)
    if (b >= bones.size()) return fail("attachments: bone out of range");
  if (point_correction.size() != P) return fail("correction: one strength per control point");
  for (const RigMuscle& m : muscles)
    if (m.driver < -1 || m.driver >= static_cast<std::int32_t>(drivers.size())) return fail("muscles: driver out of range");
  const std::size_t E = V + layer_buffer_size;
  for (const RigLayer& l : layers) {
    if (l.point_begin > l.point_end || l.point_end > P) return fail("layer " + l.name + ": control points out of range");
    if (l.muscle_begin > l.muscle_end || l.muscle_end > muscles.size()) return fail("layer " + l.name + ": muscles out of range");
    const std::size_t n = l.point_end - l.point_begin;
    for (std::uint32_t m = l.muscle_begin; m < l.muscle_end; ++m)
      if (muscles[m].basis_offset + n > muscle_basis.size()) return fail("layer " + l.name + ": muscle basis out of range");
    switch (l.kind) {
      case LayerKind::kLattice:
      case LayerKind::kTravelling: {
        if (!l.ffd) return fail("layer " + l.name + ": no lattice table");
        if (static_cast<std::size_t>(l.ffd->lattice.ControlPointCount()) != n) return fail("layer " + l.name + ": control point count");
        if (l.kind == LayerKind::kLattice) {
          if (l.ffd->order.size() != l.ffd->size() || l.ffd->output_size() != E)
            return fail("layer " + l.name + ": lattice table without outputs in the combined buffer");
          for (std::uint32_t o : l.ffd->order)
            if (o >= E) return fail("layer " + l.name + ": output out of range");
        } else if (l.carrier < 0 || static_cast<std::size_t>(l.carrier) >= J) {
          return fail("layer " + l.name + ": carrier joint out of range");
        }
        break;
      }
      case LayerKind::kCage:
        if (!l.cage || !l.cage->IsValid(&why)) return fail("layer " + l.name + ": cage table: " + why);
        if (l.cage->cage_point_count() != n) return fail("layer " + l.name + ": cage point count");
        if (l.output_offset + l.cage->point_count() > E) return fail("layer " + l.name + ": output out of range");
        break;
      case LayerKind::kPolyline:
        if (!l.polyline || !l.polyline->IsValid(&why)) return fail("layer " + l.name + ": polyline table: " + why);
        if (static_cast<std::size_t>(l.polyline->point_count) != n) return fail("layer " + l.name + ": polyline point count");
        if (l.output_offset + l.polyline->vertex_count() > E) return fail("layer " + l.name + ": output out of range");
        break;
    }
  }
  const std::size_t B = blend.vertices.size();
  if (blend.offsets.size() != B + 1 || blend.offsets.front() != 0 || blend.skin_slot.size() != B ||
      blend.slots.size() != blend.offsets.back() || blend.weights.size() != blend.slots.size())
    return fail("blend table arrays disagree");
  for (std::size_t b = 0; b < B; ++b) {
    if (blend.vertices[b] >= V) return fail("blend: vertex out of range");
    if (blend.offsets[b + 1] < blend.offsets[b]) return fail("blend: offsets must not decrease");
    if (blend.skin_slot[b] < -1 || blend.skin_slot[b] >= static_cast<std::int32_t>(S - skin_direct_count))
      return fail("blend: skin slot out of range");
  }
  for (std::size_t i = 0; i < blend.slots.size(); ++i)
    if (blend.slots[i] >= layer_buffer_size || !std::isfinite(blend.weights[i])) return fail("blend: slot out of range or weight not finite");
  if (!rest_normal_buffer.empty() && rest_normal_buffer.size() != E) return fail("rest normal buffer size");
  for (const RigContact& c : contacts) {
    if (c.layer >= layers.size()) return fail("contacts: layer out of range");
    if (c.parent_bone >= bones.size() || c.child_bone >= bones.size()) return fail("contacts: bone out of range");
    if (c.side.size() != c.vertices.size() || c.bulge.size() != c.vertices.size() || c.rest_offset.size() != c.vertices.size() ||
        !std::isfinite(c.rest_bend))
      return fail("contacts: per vertex arrays differ in length");
    if (c.triangles.size() % 3 != 0) return fail("contacts: triangles must be a multiple of 3 indices");
    if (!std::isfinite(c.gap) || c.gap < 0.0f || !std::isfinite(c.rest_volume) || !std::isfinite(c.rest_area) || !std::isfinite(c.rest_radius)) return fail("contacts: gap and rest volume must be finite");
    for (std::uint32_t v : c.vertices)
      if (v >= V) return fail("contacts: vertex out of range");
    for (std::uint32_t t : c.triangles)
      if (t >= c.vertices.size()) return fail("contacts: triangle corner out of range");
    for (std::size_t i = 0; i < c.vertices.size(); ++i)
      if (c.side[i] < -1 || c.side[i] > 1 || !std::isfinite(c.bulge[i]) || !std::isfinite(c.rest_offset[i])) return fail("contacts: side or bulge out of range");
  }
  for (const RigCorrective& c : correctives) {
    if (c.layer >= layers.size()) return fail("correctives: layer out of range");
    if (c.joints.empty()) return fail("correctives: no feature joints");
    for (std::int32_t j : c.joints)
      if (j < 0 || static_cast<std::size_t>(j) >= J) return fail("correctives: joint out of range");
    const std::size_t F = 3 * c.joints.size(), n = layers[c.layer].point_end - layers[c.layer].point_begin;
    if (c.centers.size() % F != 0) return fail("correctives: centers are not whole feature vectors");
    const std::size_t E = c.example_count();
    if (c.weights.size() != E * n || c.linear.size() != (1 + F) * n) return fail("correctives: weights disagree with the examples and points");
    if (!(c.radius > 0.0f) || !std::isfinite(c.radius)) return fail("correctives: radius must be positive");
    for (float x : c.centers)
      if (!std::isfinite(x)) return fail("correctives: centers must be finite");
    for (const Vec3f& w : c.weights)
      if (!w.allFinite()) return fail("correctives: weights must be finite");
    for (const Vec3f& w : c.linear)
      if (!w.allFinite()) return fail("correctives: weights must be finite");
  }
  if (recompute_offsets.size() != recompute_vertices.size() + 1) return fail("normal recompute offsets");
  for (std::uint32_t v : recompute_vertices)
    if (v >= V) return fail("normal recompute: vertex out of range");
  if (!recompute_offsets.empty() && recompute_offsets.back() != recompute_triangles.size()) return fail("normal recompute offsets");
  for (std::uint32_t t : recompute_triangles)
    if (t >= triangles.size() / 3) return fail("normal recompute: triangle out of range");
  return true;
}

namespace {
template <class T>
std::size_t Bytes(const core::Table<T>& v) {
  return v.size() * sizeof(T);
}
}  // namespace

std::size_t RigLayer::table_bytes() const {
  std::size_t n = 0;
  if (ffd)
    n += Bytes(ffd->s) + Bytes(ffd->t) + Bytes(ffd->u) + Bytes(ffd->cell) + Bytes(ffd->order) + Bytes(ffd->basis[0]) +
         Bytes(ffd->basis[1]) + Bytes(ffd->basis[2]);
  if (cage) n += cage->bytes();
  if (polyline) n += Bytes(polyline->segments) + Bytes(polyline->t) + Bytes(polyline->wedge) + Bytes(polyline->offsets);
  return n;
}

std::size_t Rig::bytes() const {
  std::size_t n = Bytes(rest_world_from_joint) + Bytes(rest_joint_from_world) + Bytes(rest_positions) +
                  Bytes(rest_normals) + Bytes(triangles) + Bytes(skin_joints) + Bytes(joint_from_bind) +
                  Bytes(skin_vertices) + Bytes(skin_bind_positions) + Bytes(skin_bind_normals) +
                  Bytes(skin_indices) + Bytes(skin_weights) + Bytes(bones) + Bytes(point_rest) +
                  Bytes(attach_offsets) + Bytes(attach_bone) + Bytes(attach_weight) + Bytes(point_correction) +
                  Bytes(point_rest_distance) + Bytes(muscle_basis) + Bytes(blend.vertices) + Bytes(blend.offsets) +
                  Bytes(blend.slots) + Bytes(blend.weights) + Bytes(blend.skin_slot) + Bytes(rest_normal_buffer) +
                  Bytes(recompute_vertices) + Bytes(recompute_offsets) + Bytes(recompute_triangles);
  for (const RigLayer& l : layers) n += l.table_bytes();
  for (const Driver& d : drivers) n += Bytes(d.curve.x) * 3;
  for (const RigCorrective& c : correctives) n += Bytes(c.joints) + Bytes(c.centers) + Bytes(c.weights) + Bytes(c.linear);
  for (const RigContact& c : contacts) n += Bytes(c.vertices) + Bytes(c.side) + Bytes(c.bulge) + Bytes(c.rest_offset) + Bytes(c.triangles);
  return n;
}

// -------------------------------------------------------------------------------------------------
// Instances

void RigInstance::Resize(const Rig& rig, bool with_normals) {
  const std::size_t J = static_cast<std::size_t>(rig.skeleton.joint_count()), K = rig.point_count();
  locals.assign(rig.skeleton.rest.begin(), rig.skeleton.rest.end());
  world_from_joint.assign(J, Eigen::Matrix4f::Identity());
  skin_matrices.assign(rig.skin_joints.size(), Eigen::Matrix4f::Identity());
  skin_dual_quats.assign(rig.skin_joints.size(), DualQuatJoint{});
  deltas.assign(rig.bones.size(), Eigen::Matrix4f::Identity());
  delta_dual_quats.assign(rig.bones.size(), DualQuatJoint{});
  drives.assign(rig.drivers.size(), 0.0f);
  std::size_t features = 0, examples = 0;
  for (const RigCorrective& c : rig.correctives) {
    features = std::max(features, 3 * c.joints.size());
    examples = std::max(examples, c.example_count());
  }
  if (rig.correctives.empty())
    correctives.clear();
  else
    correctives.assign(K, Vec3f::Zero());
  corrective_features.assign(features, 0.0f);
  corrective_phi.assign(examples, 0.0f);
  points.assign(rig.point_rest.begin(), rig.point_rest.end());
  driven_points = points;
  velocity.assign(K, Vec3f::Zero());
  offset.assign(K, Vec3f::Zero());
  previous_driven = points;
  previous_velocity.assign(K, Vec3f::Zero());
  frame_points.assign(K, Vec3f::Zero());
  frame_start.assign(K, Vec3f::Zero());
  time_carry = 0.0;
  has_history = false;
  std::size_t segments = 0, travelling_layers = 0;
  for (const RigLayer& l : rig.layers) {
    if (l.kind == LayerKind::kPolyline && l.point_end > l.point_begin) segments += l.point_end - l.point_begin - 1;
    if (l.kind == LayerKind::kTravelling) ++travelling_layers;
  }
  segment_rotations.assign(segments, Eigen::Quaternionf::Identity());
  const bool normals = with_normals && !rig.rest_normal_buffer.empty();
  vertex_count_ = rig.vertex_count;
  buffer.assign(rig.vertex_count + rig.layer_buffer_size, Vec3f::Zero());
  std::copy(rig.rest_positions.begin(), rig.rest_positions.end(), buffer.begin());
  normal_buffer.clear();
  if (normals) normal_buffer.assign(rig.rest_normal_buffer.begin(), rig.rest_normal_buffer.end());
  const std::size_t skin_buffered = rig.skin_vertices.size() - std::min(rig.skin_direct_count, rig.skin_vertices.size());
  skin_positions.assign(skin_buffered, Vec3f::Zero());
  skin_normals.assign(normals ? skin_buffered : 0, Vec3f::Zero());
  travelling.assign(travelling_layers, core::FfdBinding{});
  travelling_vertices.assign(travelling_layers ? rig.vertex_count : 0, 0);
  travelling_positions.assign(travelling_layers ? rig.vertex_count : 0, Vec3f::Zero());
  travelling_normals.assign(travelling_layers && normals ? rig.vertex_count : 0, Vec3f::Zero());
  // The recomputed vertices' triangles, each once (a vertex's one-ring shares its triangles with
  // its neighbours'), so a frame computes every triangle's normal once.
  recompute_faces.clear();
  recompute_face_of.clear();
  face_normals.clear();
  if (normals && !rig.recompute_triangles.empty()) {
    std::vector<std::uint32_t> local(rig.triangles.size() / 3, 0xffffffffu);
    recompute_face_of.resize(rig.recompute_triangles.size());
    for (std::size_t i = 0; i < rig.recompute_triangles.size(); ++i) {
      std::uint32_t& l = local[rig.recompute_triangles[i]];
      if (l == 0xffffffffu) {
        l = static_cast<std::uint32_t>(recompute_faces.size());
        recompute_faces.push_back(rig.recompute_triangles[i]);
      }
      recompute_face_of[i] = l;
    }
    face_normals.assign(recompute_faces.size(), Vec3f::Zero());
  }
  std::size_t contact_vertices = 0;
  for (const RigContact& c : rig.contacts) contact_vertices = std::max(contact_vertices, c.vertices.size());
  contact_scratch.assign(contact_vertices, Vec3f::Zero());
  contact_positions.assign(contact_vertices, Vec3f::Zero());
  // Size each travelling binding for every vertex, so that re-binding never allocates.
  for (std::size_t t = 0, l = 0; l < rig.layers.size(); ++l) {
    if (rig.layers[l].kind != LayerKind::kTravelling) continue;
    core::FfdBinding& b = travelling[t++];
    core::BindFfd(rig.layers[l].ffd->lattice, travelling_positions, &b);
  }
}

void RigInstance::SetRest(const Rig& rig) { std::copy(rig.skeleton.rest.begin(), rig.skeleton.rest.end(), locals.begin()); }

void RigInstance::ResetSimulation() {
  std::fill(velocity.begin(), velocity.end(), Vec3f::Zero());
  std::fill(offset.begin(), offset.end(), Vec3f::Zero());
  std::fill(previous_velocity.begin(), previous_velocity.end(), Vec3f::Zero());
  time_carry = 0.0;
  has_history = false;
}

namespace {

bool Sized(const Rig& rig, const RigInstance& in) {
  return in.locals.size() == static_cast<std::size_t>(rig.skeleton.joint_count()) &&
         in.points.size() == rig.point_count() && in.deltas.size() == rig.bones.size() &&
         in.drives.size() == rig.drivers.size() && in.skin_matrices.size() == rig.skin_joints.size() &&
         in.buffer.size() == rig.vertex_count + rig.layer_buffer_size &&
         in.skin_positions.size() == rig.skin_vertices.size() - rig.skin_direct_count &&
         in.driven_points.size() == rig.point_count() &&
         (rig.correctives.empty() || in.correctives.size() == rig.point_count()) &&
         std::all_of(rig.correctives.begin(), rig.correctives.end(),
                     [&](const RigCorrective& c) {
                       return in.corrective_features.size() >= 3 * c.joints.size() && in.corrective_phi.size() >= c.example_count();
                     }) &&
         in.frame_points.size() == rig.point_count() && in.frame_start.size() == rig.point_count() &&
         (in.normal_buffer.empty() || in.recompute_face_of.size() == rig.recompute_triangles.size()) &&
         std::all_of(rig.contacts.begin(), rig.contacts.end(),
                     [&](const RigContact& c) {
                       return in.contact_scratch.size() >= c.vertices.size() && in.contact_positions.size() >= c.vertices.size();
                     });
}

// The rigid-or-not motion of a bone from rest as a dual quaternion joint (what DQS blends).
void PoseStage(const Rig& rig, RigInstance& in) {
  LocalToModelJob{&rig.skeleton, in.locals, in.world_from_joint}.Run();
  for (std::size_t m = 0; m < rig.skin_joints.size(); ++m)
    in.skin_matrices[m] = in.world_from_joint[static_cast<std::size_t>(rig.skin_joints[m])] * rig.joint_from_bind[m];
  if (rig.skinning == SkinningMethod::kDualQuaternion) ToDualQuatJoints(in.skin_matrices, in.skin_dual_quats);
  for (std::size_t b = 0; b < rig.bones.size(); ++b) {
    const std::size_t j = static_cast<std::size_t>(rig.bones[b].joint);
    in.deltas[b] = in.world_from_joint[j] * rig.rest_joint_from_world[j];
  }
  ToDualQuatJoints(in.deltas, in.delta_dual_quats);
  for (std::size_t d = 0; d < rig.drivers.size(); ++d) {
    const Driver& driver = rig.drivers[d];
    const std::size_t j = static_cast<std::size_t>(driver.joint);
    const Eigen::Quaternionf from_rest = rig.skeleton.rest[j].rotation.conjugate() * in.locals[j].rotation;
    in.drives[d] = driver.curve.Evaluate(DriverAngle(driver, from_rest));
  }
}

// Closest point of segment [a, b] to p.
inline Vec3f ClosestOnSegment(const Vec3f& p, const Vec3f& a, const Vec3f& b) {
  const Vec3f ab = b - a;
  const float len2 = ab.squaredNorm();
  const float t = len2 > 0.0f ? std::clamp((p - a).dot(ab) / len2, 0.0f, 1.0f) : 0.0f;
  return a + t * ab;
}

}  // namespace

// -------------------------------------------------------------------------------------------------
// Control points

bool RigControlPointJob::Validate(const char** reason) const {
  if (!rig) return core::Fail(reason, "rig is null");
  if (deltas.size() != rig->bones.size() || delta_dual_quats.size() != rig->bones.size())
    return core::Fail(reason, "deltas: one per rig bone");
  if (drives.size() != rig->drivers.size()) return core::Fail(reason, "drives: one per driver");
  if (!correctives.empty() && correctives.size() != rig->point_count())
    return core::Fail(reason, "correctives: empty or one per control point");
  if (out_points.size() != rig->point_count()) return core::Fail(reason, "out_points: one per control point");
  if (!out_linear.empty() && out_linear.size() != rig->point_count())
    return core::Fail(reason, "out_linear: empty or one per control point");
  if (!core::JobRangeIsValid(begin, end, size())) return core::Fail(reason, "range outside the control points");
  return true;
}

bool RigControlPointJob::Run() const {
  if (!Validate()) return false;
  const Rig& r = *rig;
  const core::ResolvedRange range = core::ResolveJobRange(begin, end, size());
  // The layer of each point, for its muscles: walk the layers alongside.
  std::size_t layer = 0;
  for (std::size_t k = range.begin; k < range.end; ++k) {
    while (layer < r.layers.size() && k >= r.layers[layer].point_end) ++layer;
    const Vec3f& rest = r.point_rest[k];
    const std::uint32_t a0 = r.attach_offsets[k], a1 = r.attach_offsets[k + 1];
    Vec3f q;
    Eigen::Matrix3f linear;  // carries the point's offsets (muscles, correctives)
    if (a1 - a0 == 1) {
      const Eigen::Matrix4f& d = deltas[r.attach_bone[a0]];
      linear = d.topLeftCorner<3, 3>();
      q = linear * rest + d.topRightCorner<3, 1>();
    } else {
      // Dual quaternion blend of the bones' rigid parts (ScLERP for two), stretches blended linearly.
      Eigen::Vector4f br = Eigen::Vector4f::Zero(), bd = Eigen::Vector4f::Zero();
      bool rigid = true;
      const Eigen::Vector4f pivot = delta_dual_quats[r.attach_bone[a0]].real.coeffs();
      for (std::uint32_t a = a0; a < a1; ++a) {
        const DualQuatJoint& dq = delta_dual_quats[r.attach_bone[a]];
        const float w = std::copysign(r.attach_weight[a], pivot.dot(dq.real.coeffs()));
        br += w * dq.real.coeffs();
        bd += w * dq.dual.coeffs();
        rigid = rigid && dq.rigid;
      }
      const float inv = 1.0f / br.norm();
      const Eigen::Quaternionf real(br * inv), dual(bd * inv);
      const Eigen::Matrix3f rot = real.toRotationMatrix();
      const Eigen::Quaternionf tq = dual * real.conjugate();
      const Vec3f t = 2.0f * tq.vec();
      if (rigid) {
        linear = rot;
      } else {  // the stretches only when a bone has one (they are the identity otherwise)
        Eigen::Matrix3f stretch = Eigen::Matrix3f::Zero();
        for (std::uint32_t a = a0; a < a1; ++a) stretch += r.attach_weight[a] * delta_dual_quats[r.attach_bone[a]].stretch;
        linear = rot * stretch;
      }
      q = linear * rest + t;
    }
    // Chain correction: keep the point's rest distance to the bones it is attached to. Each
    // attached segment s gives a fix f_s, the point at its rest distance ρ̄_s on the ray from its
    // closest point on s; the fixes are blended by the attachment weights times a compact softmin
    // of the current distances, ω_s = a_s (1 − (d_s − d_min)/σ)₊², σ = ½ min ρ̄: the nearest bone
    // decides, so a point turned about the joint by the blend is not held at its rest distance
    // from the other bone's end (which bulges the outside of a bend and collapses the inside).
    // Every f_s is the point itself at rest, so the correction is the identity there whatever the
    // weights.
    const float c = r.point_correction[k];
    if (c > 0.0f) {
      float nearest = std::numeric_limits<float>::max(), rest_nearest = std::numeric_limits<float>::max();
      auto segment_of = [&](std::uint32_t a, Vec3f* cp) {
        const RigBone& bone = r.bones[r.attach_bone[a]];
        const Eigen::Matrix4f& d = deltas[r.attach_bone[a]];
        const Vec3f head = d.topLeftCorner<3, 3>() * bone.rest_head + d.topRightCorner<3, 1>();
        const Vec3f tail = d.topLeftCorner<3, 3>() * bone.rest_tail + d.topRightCorner<3, 1>();
        *cp = ClosestOnSegment(q, head, tail);
        return (q - *cp).norm();
      };
      for (std::uint32_t a = a0; a < a1; ++a) {
        Vec3f cp;
        nearest = std::min(nearest, segment_of(a, &cp));
        rest_nearest = std::min(rest_nearest, r.point_rest_distance[a]);
      }
      const float inv_sigma = rest_nearest > 0.0f ? 2.0f / rest_nearest : 0.0f;
      Vec3f fixed = Vec3f::Zero();
      float total = 0.0f;
      for (std::uint32_t a = a0; a < a1; ++a) {
        Vec3f cp;
        const float dist = segment_of(a, &cp);
        const float x = std::max(0.0f, 1.0f - (dist - nearest) * inv_sigma);
        const float w = r.attach_weight[a] * x * x;
        if (w <= 0.0f) continue;
        const Vec3f f = dist > 1e-12f ? Vec3f(cp + (q - cp) * (r.point_rest_distance[a] / dist)) : q;
        fixed += w * f;
        total += w;
      }
      if (total > 0.0f) q += c * (fixed / total - q);
    }
    Vec3f mu = correctives.empty() ? Vec3f::Zero() : correctives[k];
    if (layer < r.layers.size()) {
      const RigLayer& l = r.layers[layer];
      if (l.muscle_end > l.muscle_begin) {
        const std::size_t local = k - l.point_begin;
        for (std::uint32_t m = l.muscle_begin; m < l.muscle_end; ++m) {
          const RigMuscle& muscle = r.muscles[m];
          const float drive = muscle.driver < 0 ? 1.0f : drives[static_cast<std::size_t>(muscle.driver)];
          const float s = muscle.value * drive;
          if (s != 0.0f) mu += s * r.muscle_basis[muscle.basis_offset + local];
        }
      }
    }
    if (!correctives.empty() || !mu.isZero()) q += linear * mu;
    out_points[k] = q;
    if (!out_linear.empty()) out_linear[k] = linear;
  }
  return true;
}

// -------------------------------------------------------------------------------------------------
// Secondary motion

void StepRigSecondary(const Rig& rig, RigInstance& in) {
  const float h = static_cast<float>(kRigSecondaryStep), inv_h = 1.0f / h;
  for (const RigLayer& l : rig.layers) {
    const RigSecondary& s = l.secondary;
    for (std::uint32_t k = l.point_begin; k < l.point_end; ++k) {
      const Vec3f& driven = in.driven_points[k];
      if (!s.enabled() || !in.has_history) {
        in.previous_velocity[k] = Vec3f::Zero();
        in.previous_driven[k] = driven;
        in.offset[k] = Vec3f::Zero();
        in.velocity[k] = Vec3f::Zero();
        in.points[k] = driven;
        continue;
      }
      // The driven point's velocity over this step and its acceleration since the last one.
      const Vec3f v = (driven - in.previous_driven[k]) * inv_h;
      const Vec3f acc = (v - in.previous_velocity[k]) * inv_h;
      // ë + 2ζω ė + ω² e = −a: particular solution e_p = −a/ω², the rest exactly by Φ.
      const Vec3f ep = -acc * s.inv_omega2;
      const Vec3f y0 = in.offset[k] - ep, v0 = in.velocity[k];
      in.offset[k] = s.phi[0] * y0 + s.phi[1] * v0 + ep;
      in.velocity[k] = s.phi[2] * y0 + s.phi[3] * v0;
      in.previous_velocity[k] = v;
      in.previous_driven[k] = driven;
      in.points[k] = driven + in.offset[k];
    }
  }
  in.has_history = true;
}

void SkipRigSecondary(const Rig& rig, RigInstance& in) {
  std::copy(in.driven_points.begin(), in.driven_points.begin() + static_cast<std::ptrdiff_t>(rig.point_count()),
            in.points.begin());
}

void EvaluateRigCorrectives(const Rig& rig, RigInstance& in) {
  if (rig.correctives.empty() || in.correctives.size() != rig.point_count()) return;
  std::fill(in.correctives.begin(), in.correctives.end(), Vec3f::Zero());
  for (const RigCorrective& c : rig.correctives) {
    const std::size_t F = 3 * c.joints.size(), E = c.example_count();
    if (in.corrective_features.size() < F || in.corrective_phi.size() < E) continue;
    float* q = in.corrective_features.data();
    for (std::size_t i = 0; i < c.joints.size(); ++i) {
      const auto j = static_cast<std::size_t>(c.joints[i]);
      const Vec3f l = RotationLog(rig.skeleton.rest[j].rotation.conjugate() * in.locals[j].rotation);
      q[3 * i] = l.x();
      q[3 * i + 1] = l.y();
      q[3 * i + 2] = l.z();
    }
    float* phi = in.corrective_phi.data();
    const float inv_r2 = 1.0f / (c.radius * c.radius);
    for (std::size_t e = 0; e < E; ++e) {
      float d2 = 0.0f;
      for (std::size_t i = 0; i < F; ++i) {
        const float d = q[i] - c.centers[e * F + i];
        d2 += d * d;
      }
      const float r = std::sqrt(d2);
      phi[e] = c.kernel == RbfKernel::kLinear ? r : c.kernel == RbfKernel::kCubic ? r * r * r : std::exp(-d2 * inv_r2);
    }
    const RigLayer& l = rig.layers[c.layer];
    const std::size_t n = l.point_end - l.point_begin;
    for (std::size_t k = 0; k < n; ++k) {
      Vec3f g = c.linear[k];
      for (std::size_t i = 0; i < F; ++i) g += q[i] * c.linear[(1 + i) * n + k];
      for (std::size_t e = 0; e < E; ++e) g += phi[e] * c.weights[e * n + k];
      in.correctives[l.point_begin + k] += g;
    }
  }
}

bool PoseRigPoints(const Rig& rig, RigInstance& in, core::TaskRunner& runner) {
  if (!Sized(rig, in)) return false;
  PoseStage(rig, in);
  EvaluateRigCorrectives(rig, in);
  RigControlPointJob job;
  job.rig = &rig;
  job.deltas = in.deltas;
  job.delta_dual_quats = in.delta_dual_quats;
  job.drives = in.drives;
  job.out_points = in.driven_points;
  if (in.correctives.size() == rig.point_count()) job.correctives = in.correctives;
  return core::RunParallel(job, runner, 1024);
}

// -------------------------------------------------------------------------------------------------
// Skin

bool RigBlendJob::Validate(const char** reason) const {
  if (!rig) return core::Fail(reason, "rig is null");
  const std::size_t E = rig->vertex_count + rig->layer_buffer_size;
  if (buffer.size() != E) return core::Fail(reason, "buffer: #V + layer buffer entries");
  const std::size_t buffered = rig->skin_vertices.size() - rig->skin_direct_count;
  if (skin_positions.size() != buffered) return core::Fail(reason, "skin_positions: one per buffered skinned vertex");
  if (!normal_buffer.empty() && (normal_buffer.size() != E || skin_normals.size() != buffered))
    return core::Fail(reason, "normals: buffer and skin normals sized like the positions");
  if (!core::JobRangeIsValid(begin, end, size())) return core::Fail(reason, "range outside the blended vertices");
  return true;
}

bool RigBlendJob::Run() const {
  if (!Validate()) return false;
  const RigBlendTable& t = rig->blend;
  const std::size_t V = rig->vertex_count;
  const Vec3f* layer = buffer.data() + V;
  const Vec3f* layer_n = normal_buffer.empty() ? nullptr : normal_buffer.data() + V;
  const core::ResolvedRange range = core::ResolveJobRange(begin, end, size());
  for (std::size_t b = range.begin; b < range.end; ++b) {
    const std::size_t v = t.vertices[b];
    if (t.offsets[b] == t.offsets[b + 1] && t.skin_slot[b] >= 0) {  // no layer: the skin as it is
      const std::size_t s = static_cast<std::size_t>(t.skin_slot[b]);
      buffer[v] = skin_positions[s];
      if (layer_n) normal_buffer[v] = skin_normals[s];
      continue;
    }
    Vec3f x = Vec3f::Zero(), n = Vec3f::Zero();
    float sum = 0.0f;
    for (std::uint32_t e = t.offsets[b]; e < t.offsets[b + 1]; ++e) {
      const float w = t.weights[e];
      x += w * layer[t.slots[e]];
      if (layer_n) n += w * layer_n[t.slots[e]];
      sum += w;
    }
    if (t.skin_slot[b] >= 0) {
      const float w = 1.0f - sum;
      const std::size_t s = static_cast<std::size_t>(t.skin_slot[b]);
      x += w * skin_positions[s];
      if (layer_n) n += w * skin_normals[s];
    }
    buffer[v] = x;
    if (layer_n) normal_buffer[v] = core::SafeNormalized(n);
  }
  return true;
}

namespace {

// Area-weighted normals of the deformed one-ring of the listed vertices: every triangle's normal
// once, then per vertex the sum over its triangles in the table's order.
void RecomputeNormals(const Rig& rig, RigInstance& in, core::TaskRunner& runner) {
  if (in.normal_buffer.empty() || rig.recompute_vertices.empty()) return;
  const Vec3f* x = in.buffer.data();
  runner.ParallelFor(in.recompute_faces.size(), 4096, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
      const std::uint32_t* tri = &rig.triangles[3 * static_cast<std::size_t>(in.recompute_faces[i])];
      in.face_normals[i] = (x[tri[1]] - x[tri[0]]).cross(x[tri[2]] - x[tri[0]]);
    }
  });
  runner.ParallelFor(rig.recompute_vertices.size(), 4096, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
      Vec3f n = Vec3f::Zero();
      for (std::uint32_t f = rig.recompute_offsets[i]; f < rig.recompute_offsets[i + 1]; ++f)
        n += in.face_normals[in.recompute_face_of[f]];
      in.normal_buffer[rig.recompute_vertices[i]] = core::SafeNormalized(n);
    }
  });
}

void TravellingStage(const Rig& rig, RigInstance& in, core::TaskRunner& runner) {
  std::size_t t = 0;
  const bool normals = !in.normal_buffer.empty();
  for (const RigLayer& l : rig.layers) {
    if (l.kind != LayerKind::kTravelling) continue;
    core::FfdBinding& binding = in.travelling[t++];
    // The lattice now: the rest lattice carried by the carrier joint's motion from rest.
    const std::size_t j = static_cast<std::size_t>(l.carrier);
    const Eigen::Matrix4f delta = in.world_from_joint[j] * rig.rest_joint_from_world[j];
    core::FfdLattice lattice = l.ffd->lattice;
    lattice.origin = delta.topLeftCorner<3, 3>() * lattice.origin + delta.topRightCorner<3, 1>();
    lattice.axes = delta.topLeftCorner<3, 3>() * lattice.axes;
    // Gather the vertices inside its box, bind them, deform them, scatter them back.
    const Eigen::Matrix3f inv = lattice.axes.inverse();
    std::size_t count = 0;
    for (std::size_t v = 0; v < rig.vertex_count; ++v) {
      const Vec3f local = inv * (in.buffer[v] - lattice.origin);
      if ((local.array() >= 0.0f).all() && (local.array() <= 1.0f).all()) {
        in.travelling_vertices[count] = static_cast<std::uint32_t>(v);
        in.travelling_positions[count] = in.buffer[v];
        if (normals) in.travelling_normals[count] = in.normal_buffer[v];
        ++count;
      }
    }
    if (count == 0) continue;
    const std::span<Vec3f> positions(in.travelling_positions.data(), count);
    core::BindFfd(lattice, positions, &binding);
    const std::span<const Vec3f> points(in.points.data() + l.point_begin, l.point_end - l.point_begin);
    core::FfdJob job;
    job.binding = &binding;
    job.control_points = points;
    job.out_positions = positions;
    if (normals) {
      job.in_normals = std::span<const Vec3f>(in.travelling_normals.data(), count);
      job.out_normals = std::span<Vec3f>(in.travelling_normals.data(), count);
    }
    core::RunParallel(job, runner);
    for (std::size_t i = 0; i < count; ++i) {
      in.buffer[in.travelling_vertices[i]] = in.travelling_positions[i];
      if (normals) in.normal_buffer[in.travelling_vertices[i]] = in.travelling_normals[i];
    }
  }
}

}  // namespace

bool DeformRigSkin(const Rig& rig, RigInstance& in, core::TaskRunner& runner) {
  if (!Sized(rig, in)) return false;
  const bool normals = !in.normal_buffer.empty();
  const std::span<Vec3f> buffer(in.buffer);
  const std::span<Vec3f> normal_buffer(in.normal_buffer);
  // Layers.
  std::size_t segment = 0;
  for (const RigLayer& l : rig.layers) {
    const std::span<const Vec3f> points(in.points.data() + l.point_begin, l.point_end - l.point_begin);
    switch (l.kind) {
      case LayerKind::kLattice: {
        core::FfdJob job;
        job.binding = l.ffd.get();
        job.control_points = points;
        job.out_positions = buffer;
        if (normals) {
          job.in_normals = rig.rest_normal_buffer;
          job.out_normals = normal_buffer;
        }
        core::RunParallel(job, runner);
        break;
      }
      case LayerKind::kCage: {
        core::CageJob job;
        job.table = l.cage.get();
        job.cage_points = points;
        job.out_positions = buffer.subspan(l.output_offset, l.cage->point_count());
        core::RunParallel(job, runner);
        break;
      }
      case LayerKind::kPolyline: {
        // Each segment turns with its bone (the bone's twist included), not by the minimal rotation.
        const std::size_t segments = points.size() - 1;
        for (std::size_t s = 0; s < segments; ++s) {
          const std::uint32_t a = rig.attach_offsets[l.point_begin + s];
          in.segment_rotations[segment + s] = in.delta_dual_quats[rig.attach_bone[a]].real;
        }
        core::PolylineJob job;
        job.binding = l.polyline.get();
        job.deformed = points;
        job.rotations = std::span<const Eigen::Quaternionf>(in.segment_rotations.data() + segment, segments);
        job.out_positions = buffer.subspan(l.output_offset, l.polyline->vertex_count());
        core::RunParallel(job, runner);
        segment += segments;
        break;
      }
      case LayerKind::kTravelling:
        break;  // after the blend
    }
  }
  // The character's own skinning where the layers do not cover: straight into the output for the
  // vertices no layer reaches (runs of consecutive vertices in place, the rest in chunks through a
  // small stack buffer, scattered), into the skin buffer for those the blend mixes.
  if (!rig.skin_vertices.empty()) {
    const std::size_t K = static_cast<std::size_t>(rig.influences), direct = rig.skin_direct_count;
    const bool skin_normals = normals && !rig.skin_bind_normals.empty();
    auto job_over = [&](std::size_t b, std::size_t e) {
      SkinningJob job;
      job.method = rig.skinning;
      job.world_from_bind = in.skin_matrices;
      job.dual_quats = in.skin_dual_quats;
      job.influences = rig.influences;
      job.joints = std::span<const std::uint16_t>(rig.skin_indices).subspan(b * K, (e - b) * K);
      job.weights = std::span<const float>(rig.skin_weights).subspan(b * K, (e - b) * K);
      job.in_positions = std::span<const Vec3f>(rig.skin_bind_positions).subspan(b, e - b);
      if (skin_normals) job.in_normals = std::span<const Vec3f>(rig.skin_bind_normals).subspan(b, e - b);
      return job;
    };
    runner.ParallelFor(direct, core::kDefaultVertexGrain, [&](std::size_t b, std::size_t e) {
      constexpr std::size_t kChunk = 256;
      Vec3f p[kChunk], n[kChunk];
      for (std::size_t c = b; c < e;) {
        // Runs of consecutive vertices (a mesh's vertices no layer reaches come in a few long
        // runs) are skinned in place, scattered stretches through the stack buffer: the same
        // bits either way, each vertex is skinned on its own.
        std::size_t r = c + 1;
        while (r < e && rig.skin_vertices[r] == rig.skin_vertices[r - 1] + 1) ++r;
        if (r - c >= 32) {
          const std::uint32_t first = rig.skin_vertices[c];
          SkinningJob job = job_over(c, r);
          job.out_positions = buffer.subspan(first, r - c);
          if (skin_normals) job.out_normals = normal_buffer.subspan(first, r - c);
          job.Run();
          c = r;
          continue;
        }
        const std::size_t ce = std::min(e, c + kChunk);
        SkinningJob job = job_over(c, ce);
        job.out_positions = std::span<Vec3f>(p, ce - c);
        if (skin_normals) job.out_normals = std::span<Vec3f>(n, ce - c);
        job.Run();
        for (std::size_t i = c; i < ce; ++i) {
          const std::uint32_t v = rig.skin_vertices[i];
          in.buffer[v] = p[i - c];
          if (skin_normals) in.normal_buffer[v] = n[i - c];
        }
        c = ce;
      }
    });
    if (rig.skin_vertices.size() > direct) {
      SkinningJob job = job_over(direct, rig.skin_vertices.size());
      job.out_positions = in.skin_positions;
      if (skin_normals) job.out_normals = in.skin_normals;
      core::RunParallel(job, runner);
    }
  }
  // Blend.
  RigBlendJob blend;
  blend.rig = &rig;
  blend.buffer = buffer;
  blend.skin_positions = in.skin_positions;
  if (normals) {
    blend.normal_buffer = normal_buffer;
    blend.skin_normals = in.skin_normals;
  }
  core::RunParallel(blend, runner, 4096);
  ApplyRigContacts(rig, in);
  RecomputeNormals(rig, in, runner);
  TravellingStage(rig, in, runner);
  return true;
}

bool EvaluateRig(const Rig& rig, RigInstance& in, double dt, core::TaskRunner& runner) {
  if (!Sized(rig, in)) return false;
  bool simulate = false;
  for (const RigLayer& l : rig.layers) simulate = simulate || l.secondary.enabled();
  if (!PoseRigPoints(rig, in, runner)) return false;
  if (!simulate) {
    SkipRigSecondary(rig, in);
  } else if (!in.has_history || !(dt > 0.0)) {
    in.has_history = false;
    in.time_carry = 0.0;
    StepRigSecondary(rig, in);  // starts at the driven shape
  } else {
    // Whole internal steps, towards driven points interpolated linearly from the last step's to
    // this frame's; the remainder carries to the next frame.
    in.time_carry += dt;
    const double steps_real = std::floor(in.time_carry / kRigSecondaryStep);
    const std::size_t steps = static_cast<std::size_t>(std::min(steps_real, 1e6));
    in.time_carry -= steps_real * kRigSecondaryStep;
    const std::size_t K = rig.point_count();
    std::copy(in.driven_points.begin(), in.driven_points.begin() + static_cast<std::ptrdiff_t>(K), in.frame_points.begin());
    std::copy(in.previous_driven.begin(), in.previous_driven.begin() + static_cast<std::ptrdiff_t>(K), in.frame_start.begin());
    for (std::size_t s = 1; s <= steps; ++s) {
      const float f = static_cast<float>(s) / static_cast<float>(steps);
      for (std::size_t k = 0; k < K; ++k)
        in.driven_points[k] = s == steps ? in.frame_points[k] : Vec3f(in.frame_start[k] + f * (in.frame_points[k] - in.frame_start[k]));
      StepRigSecondary(rig, in);
    }
    if (steps == 0)
      for (std::size_t k = 0; k < K; ++k) in.points[k] = in.driven_points[k] + in.offset[k];
  }
  return DeformRigSkin(rig, in, runner);
}

}  // namespace exo::rig
