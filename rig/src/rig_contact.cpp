// Contact and volume at the bends of joint lattices (RigContact in exo/rig/rig.h).
#include <algorithm>
#include <cmath>

#include "exo/rig/rig.h"

namespace exo::rig {

using core::Vec3f;

namespace {

float Smoothstep(float x) {
  x = std::clamp(x, 0.0f, 1.0f);
  return x * x * (3.0f - 2.0f * x);
}

// The bend angle at which contact is fully on: below it the gate ramps from 0 at rest.
constexpr float kContactRampAngle = 0.5f;  // radians (~29°)

struct Posed {
  Vec3f joint, dp, dc, n;  // joint, unit parent and child directions, bisector plane normal
  Vec3f inner_p, inner_c;  // per side: the unit direction into the bend, across its bone
  float bend_gate = 0.0f;
};

Vec3f Apply(const Eigen::Matrix4f& m, const Vec3f& p) { return m.topLeftCorner<3, 3>() * p + m.topRightCorner<3, 1>(); }

Vec3f Across(const Vec3f& v, const Vec3f& axis) { return v - v.dot(axis) * axis; }

Posed PoseOf(const Rig& rig, const RigContact& c, const RigInstance& in) {
  const RigBone& pb = rig.bones[c.parent_bone];
  const RigBone& cb = rig.bones[c.child_bone];
  const Eigen::Matrix4f& Dp = in.deltas[c.parent_bone];
  const Eigen::Matrix4f& Dc = in.deltas[c.child_bone];
  Posed p;
  p.joint = Apply(Dc, cb.rest_head);
  p.dp = core::SafeNormalized(Vec3f(Apply(Dp, pb.rest_tail) - Apply(Dp, pb.rest_head)));
  p.dc = core::SafeNormalized(Vec3f(Apply(Dc, cb.rest_tail) - p.joint));
  p.n = core::SafeNormalized(Vec3f(p.dp + p.dc));
  const float cosine = std::clamp(p.dp.dot(p.dc), -1.0f, 1.0f);
  const float bend = std::acos(cosine) - c.rest_bend;  // how much further than at rest
  p.bend_gate = Smoothstep(bend / kContactRampAngle);
  const Vec3f inside = p.dc - p.dp;  // both bones turn towards it
  p.inner_p = core::SafeNormalized(Across(inside, p.dp));
  p.inner_c = core::SafeNormalized(Across(inside, p.dc));
  return p;
}

// How much a vertex at x on `side` faces the inside of the bend, in [0, 1] (times the bend gate).
float InnerGate(const Posed& p, int side, const Vec3f& x) {
  if (p.bend_gate <= 0.0f) return 0.0f;
  const Vec3f& axis = side > 0 ? p.dc : p.dp;
  const Vec3f radial = core::SafeNormalized(Across(Vec3f(x - p.joint), axis));
  const float facing = radial.dot(side > 0 ? p.inner_c : p.inner_p);
  return p.bend_gate * Smoothstep(facing / 0.5f);
}

// Pulls vertex i at x back to its side of the bisector plane if it crossed it, `gap` short of it
// (never past where it was at rest; the vertices on the plane at rest are held as close to it as
// they were). Returns how far the contact holds it, in [0, 1]; turns its normal (when given) to
// face the other side as far as it was moved relative to the gap (continuous in the pose).
__attribute__((always_inline)) inline float ContactVertex(const RigContact& c, const Posed& p, std::size_t i, Vec3f& x,
                                                          Vec3f* normal) {
  const int side = c.side[i];
  const float s = (x - p.joint).dot(p.n);
  const float rest = c.rest_offset[i];
  const float depth = side < 0 ? s - std::max(-c.gap, rest) : side > 0 ? std::min(c.gap, rest) - s : std::abs(s) - std::abs(rest);
  if (depth <= 0.0f) return 0.0f;
  const float g = side != 0 ? InnerGate(p, side, x) : std::max(InnerGate(p, -1, x), InnerGate(p, 1, x));
  if (g <= 0.0f) return 0.0f;
  const float sign = side < 0 ? -1.0f : side > 0 ? 1.0f : (s > 0.0f ? -1.0f : 1.0f);
  x += (sign * g * depth) * p.n;
  const float held = g * depth / std::max(4.0f * c.gap, 1e-20f);
  if (normal && side != 0) {
    const float t = std::min(1.0f, held);
    *normal = core::SafeNormalized(Vec3f((1.0f - t) * *normal + t * (side < 0 ? p.n : Vec3f(-p.n))));
  }
  return g * Smoothstep(depth / std::max(4.0f * c.gap, 1e-20f));
}

// Cone volume of the region from the joint, and its derivative along the field b, from the
// vertices' positions relative to the joint gathered in e (contiguous, in the region's order).
void Volume(const RigContact& c, const Vec3f* e, const Vec3f* b, double* volume, double* derivative) {
  double v = 0.0, dv = 0.0;
  const std::size_t T = c.triangles.size() / 3;
  const std::uint32_t* tri = c.triangles.data();
  for (std::size_t t = 0; t < T; ++t, tri += 3) {
    const Vec3f& ea = e[tri[0]];
    const Vec3f& eb = e[tri[1]];
    const Vec3f& ec = e[tri[2]];
    v += static_cast<double>(ea.dot(eb.cross(ec)));
    // ∂V/∂α = ∫ b·n dA: exact for b linear over each triangle, and the cone's sides do not move
    // (b is 0 at the region's border), so one cross product (the face's normal) does it.
    dv += static_cast<double>((eb - ea).cross(ec - ea).dot(b[tri[0]] + b[tri[1]] + b[tri[2]]));
  }
  *volume = v / 6.0;
  *derivative = dv / 6.0;  // (½ N_t) · (b_a + b_b + b_c)/3
}

// Closest point of the segment [a, b] to x.
__attribute__((always_inline)) inline Vec3f Closest(const Vec3f& x, const Vec3f& a, const Vec3f& b) {
  const Vec3f ab = b - a;
  const float len2 = ab.squaredNorm();
  const float t = len2 > 0.0f ? std::clamp((x - a).dot(ab) / len2, 0.0f, 1.0f) : 0.0f;
  return a + t * ab;
}

// One contact and volume pass over a region: contact, the bulge field b and the positions
// relative to the joint e in one pass over the vertices, the cone volume and its derivative along
// b over the triangles, then the Newton step and contact again in one more pass.
void ContactAndVolume(const Rig& rig, const RigContact& c, const Posed& p, RigInstance& in) {
  const bool contact = c.contact && p.bend_gate > 0.0f;
  const bool volume = c.preserve_volume && !c.triangles.empty() && std::abs(c.rest_volume) > 0.0f;
  Vec3f* normals = in.normal_buffer.empty() ? nullptr : in.normal_buffer.data();
  if (!volume) {
    if (contact)
      for (std::size_t i = 0; i < c.vertices.size(); ++i)
        (void)ContactVertex(c, p, i, in.buffer[c.vertices[i]], normals ? normals + c.vertices[i] : nullptr);
    return;
  }
  const RigBone& pb = rig.bones[c.parent_bone];
  const RigBone& cb = rig.bones[c.child_bone];
  const Vec3f p_head = Apply(in.deltas[c.parent_bone], pb.rest_head), c_tail = Apply(in.deltas[c.child_bone], cb.rest_tail);
  Vec3f* b = in.contact_scratch.data();
  Vec3f* e = in.contact_positions.data();
  for (std::size_t i = 0; i < c.vertices.size(); ++i) {
    Vec3f& x = in.buffer[c.vertices[i]];
    const float hold = contact ? ContactVertex(c, p, i, x, normals ? normals + c.vertices[i] : nullptr) : 0.0f;
    e[i] = x - p.joint;
    // Away from the vertex's bone segment, never where it is pressed in contact.
    const Vec3f foot = c.side[i] > 0 ? Closest(x, p.joint, c_tail) : Closest(x, p_head, p.joint);
    const Vec3f away = x - foot;
    const float distance = away.norm();
    b[i] = distance > 0.0f ? Vec3f((c.bulge[i] * (1.0f - hold) / distance) * away) : Vec3f::Zero();
  }
  double v = 0.0, dv = 0.0;
  Volume(c, e, b, &v, &dv);
  const double rest = c.rest_volume;
  // The field must let the region grow (an outward bulge); otherwise there is nothing to do.
  if (!(dv > 1e-12 * std::abs(rest))) return;
  // Off within the round-off of the skin's float positions (a layer of 4e-6 of their magnitude
  // over the region's area), fully on from ten times it: continuous, and the rest pose and rigid
  // motions of it stay exactly what they are.
  const double noise = static_cast<double>(c.rest_area) * 4e-6 * (static_cast<double>(p.joint.norm()) + c.rest_radius);
  const float on = noise > 0.0 ? Smoothstep(static_cast<float>((std::abs(rest - v) - noise) / (9.0 * noise))) : 1.0f;
  if (on <= 0.0f) return;
  // With a tolerance τ the step restores f(d) = d − τ tanh(d/τ) of the relative deficit d: C∞ in
  // the pose, about d³/3τ² for small bends and d − τ for large ones, so |V − V̄| ≤ τ|V̄|.
  double deficit = rest - v;
  if (c.volume_tolerance > 0.0f) {
    const double tau = static_cast<double>(c.volume_tolerance) * std::abs(rest);
    deficit -= tau * std::tanh(deficit / tau);
  }
  const double alpha = on * deficit / dv;
  if (!std::isfinite(alpha)) return;
  const float a = static_cast<float>(alpha);
  for (std::size_t i = 0; i < c.vertices.size(); ++i) {
    Vec3f& x = in.buffer[c.vertices[i]];
    x += a * b[i];
    // The bulge may not push a side across the plane.
    if (contact) (void)ContactVertex(c, p, i, x, normals ? normals + c.vertices[i] : nullptr);
  }
}

}  // namespace

void ApplyRigContacts(const Rig& rig, RigInstance& in) {
  for (const RigContact& c : rig.contacts) {
    if (in.contact_scratch.size() < c.vertices.size() || in.contact_positions.size() < c.vertices.size()) return;
    // A joint turned by less than 1e-4 rad from its rest (rigidly, no scale) changes no volume above
    // round-off and bends nothing into contact: the stage would do nothing.
    const DualQuatJoint& qp = in.delta_dual_quats[c.parent_bone];
    const DualQuatJoint& qc = in.delta_dual_quats[c.child_bone];
    if (qp.rigid && qc.rigid && (qp.real.conjugate() * qc.real).vec().norm() < 5e-5f) {
      const Vec3f head = rig.bones[c.child_bone].rest_head;
      const float apart = (Apply(in.deltas[c.parent_bone], head) - Apply(in.deltas[c.child_bone], head)).norm();
      if (apart <= 1e-4f * c.rest_radius) continue;
    }
    const Posed p = PoseOf(rig, c, in);
    ContactAndVolume(rig, c, p, in);
  }
}

}  // namespace exo::rig
