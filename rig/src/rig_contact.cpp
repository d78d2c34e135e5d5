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

// Pulls vertices that crossed the bisector plane back to their side, `gap` short of it; `pressed`
// (when given) receives per vertex how far it is held by the contact, in [0, 1].
void Contact(const RigContact& c, const Posed& p, RigInstance& in, float* pressed) {
  if (pressed) std::fill(pressed, pressed + c.vertices.size(), 0.0f);
  if (p.bend_gate <= 0.0f) return;
  const bool normals = !in.normal_buffer.empty();
  for (std::size_t i = 0; i < c.vertices.size(); ++i) {
    const int side = c.side[i];
    Vec3f& x = in.buffer[c.vertices[i]];
    const float s = (x - p.joint).dot(p.n);
    // > 0: crossed the plane (never past where the vertex was at rest; the vertices on the plane at
    // rest are held as close to it as they were).
    const float rest = c.rest_offset[i];
    const float depth = side < 0 ? s - std::max(-c.gap, rest) : side > 0 ? std::min(c.gap, rest) - s : std::abs(s) - std::abs(rest);
    if (depth <= 0.0f) continue;
    const float g = side != 0 ? InnerGate(p, side, x) : std::max(InnerGate(p, -1, x), InnerGate(p, 1, x));
    if (g <= 0.0f) continue;
    if (pressed) pressed[i] = g * Smoothstep(depth / std::max(4.0f * c.gap, 1e-20f));
    const float sign = side < 0 ? -1.0f : side > 0 ? 1.0f : (s > 0.0f ? -1.0f : 1.0f);
    const Vec3f push = sign * (g * depth) * p.n;
    x += push;
    if (normals) {
      // Pressed flat: the normal turns to face the other side, as far as the vertex was moved
      // relative to the gap (continuous in the pose).
      Vec3f& nv = in.normal_buffer[c.vertices[i]];
      const float t = std::min(1.0f, g * depth / std::max(4.0f * c.gap, 1e-20f));
      if (side != 0) nv = core::SafeNormalized(Vec3f((1.0f - t) * nv + t * (side < 0 ? p.n : Vec3f(-p.n))));
    }
  }
}

// Cone volume of the region from the joint, and its derivative along the field b.
void Volume(const RigContact& c, const Posed& p, const RigInstance& in, const Vec3f* b, double* volume,
            double* derivative) {
  double v = 0.0, dv = 0.0;
  const std::size_t T = c.triangles.size() / 3;
  for (std::size_t t = 0; t < T; ++t) {
    const std::uint32_t ia = c.triangles[3 * t], ib = c.triangles[3 * t + 1], ic = c.triangles[3 * t + 2];
    const Vec3f ea = in.buffer[c.vertices[ia]] - p.joint, eb = in.buffer[c.vertices[ib]] - p.joint,
                ec = in.buffer[c.vertices[ic]] - p.joint;
    const Vec3f bc = eb.cross(ec);
    v += static_cast<double>(ea.dot(bc));
    if (b) dv += static_cast<double>(b[ia].dot(bc) + b[ib].dot(ec.cross(ea)) + b[ic].dot(ea.cross(eb)));
  }
  *volume = v / 6.0;
  if (derivative) *derivative = dv / 6.0;
}

// Closest point of the segment [a, b] to x.
__attribute__((always_inline)) inline Vec3f Closest(const Vec3f& x, const Vec3f& a, const Vec3f& b) {
  const Vec3f ab = b - a;
  const float len2 = ab.squaredNorm();
  const float t = len2 > 0.0f ? std::clamp((x - a).dot(ab) / len2, 0.0f, 1.0f) : 0.0f;
  return a + t * ab;
}

void PreserveVolume(const Rig& rig, const RigContact& c, const Posed& p, RigInstance& in, const float* pressed) {
  if (c.triangles.empty() || !(std::abs(c.rest_volume) > 0.0f)) return;
  const RigBone& pb = rig.bones[c.parent_bone];
  const RigBone& cb = rig.bones[c.child_bone];
  const Eigen::Matrix4f& Dp = in.deltas[c.parent_bone];
  const Eigen::Matrix4f& Dc = in.deltas[c.child_bone];
  const Vec3f p_head = Apply(Dp, pb.rest_head), c_tail = Apply(Dc, cb.rest_tail);
  Vec3f* b = in.contact_scratch.data();
  for (std::size_t i = 0; i < c.vertices.size(); ++i) {
    const int side = c.side[i];
    const Vec3f& x = in.buffer[c.vertices[i]];
    // Away from the vertex's bone segment, never where it is pressed in contact.
    const Vec3f foot = side > 0 ? Closest(x, p.joint, c_tail) : Closest(x, p_head, p.joint);
    const Vec3f away = x - foot;
    const float distance = away.norm();
    const float hold = pressed ? pressed[i] : 0.0f;
    b[i] = distance > 0.0f ? Vec3f((c.bulge[i] * (1.0f - hold) / distance) * away) : Vec3f::Zero();
  }
  double v = 0.0, dv = 0.0;
  Volume(c, p, in, b, &v, &dv);
  const double rest = c.rest_volume;
  // The field must let the region grow (an outward bulge); otherwise there is nothing to do.
  if (!(dv > 1e-12 * std::abs(rest))) return;
  // Off within the round-off of the skin's float positions (a layer of 4e-6 of their magnitude
  // over the region's area), fully on from ten times it: continuous, and the rest pose and rigid
  // motions of it stay exactly what they are.
  const double noise = static_cast<double>(c.rest_area) * 4e-6 * (static_cast<double>(p.joint.norm()) + c.rest_radius);
  const float on = noise > 0.0 ? Smoothstep(static_cast<float>((std::abs(rest - v) - noise) / (9.0 * noise))) : 1.0f;
  if (on <= 0.0f) return;
  const double alpha = on * (rest - v) / dv;
  if (!std::isfinite(alpha)) return;
  const float a = static_cast<float>(alpha);
  for (std::size_t i = 0; i < c.vertices.size(); ++i) in.buffer[c.vertices[i]] += a * b[i];
}

}  // namespace

void ApplyRigContacts(const Rig& rig, RigInstance& in) {
  for (const RigContact& c : rig.contacts) {
    if (in.contact_scratch.size() < c.vertices.size() || in.contact_pressed.size() < c.vertices.size()) return;
    const Posed p = PoseOf(rig, c, in);
    float* pressed = in.contact_pressed.data();
    if (c.contact) Contact(c, p, in, pressed);
    if (c.preserve_volume) {
      PreserveVolume(rig, c, p, in, c.contact ? pressed : nullptr);
      if (c.contact) Contact(c, p, in, nullptr);  // the bulge may not push a side across the plane
    }
  }
}

}  // namespace exo::rig
