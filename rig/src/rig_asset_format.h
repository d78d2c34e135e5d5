// rig/src/rig_asset_format.h — the sections of the compiled rig (docs/asset.md), written once for
// both directions: each Io* function visits the fields of one section in file order with an
// archive that either appends them (AssetWriter, offline) or reads them (AssetReader, runtime:
// bounds-checked, counts checked against the bytes left before allocating, floats finite).
// Semantic checks (indices, offsets) are the reader's separate pass (rig_asset.cpp).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "exo/core/table.h"
#include "exo/rig/rig.h"
#include "exo/rig/rig_asset.h"

namespace exo::rig::asset {

/// The sections, in file order: tag (4 ASCII bytes as a little-endian u32) and name.
struct SectionInfo {
  char tag[5];
  const char* name;
};
inline constexpr SectionInfo kSections[] = {
    {"SKEL", "skeleton"}, {"SKIN", "skin"},     {"DRIV", "drivers"},  {"PNTS", "points"},
    {"MUSC", "muscles"},  {"LAYR", "layers"},   {"BLND", "blend"},    {"CONT", "contacts"},
    {"NRML", "normals"},  {"ANIM", "animations"}, {"CORR", "correctives"},
};
inline constexpr std::size_t kSectionCount = sizeof(kSections) / sizeof(kSections[0]);
inline constexpr std::size_t kSectionEntrySize = 24;  // u32 tag, u32 reserved, u64 offset, u64 size

inline std::uint32_t TagValue(const char* t) {
  return static_cast<std::uint32_t>(static_cast<unsigned char>(t[0])) |
         static_cast<std::uint32_t>(static_cast<unsigned char>(t[1])) << 8 |
         static_cast<std::uint32_t>(static_cast<unsigned char>(t[2])) << 16 |
         static_cast<std::uint32_t>(static_cast<unsigned char>(t[3])) << 24;
}

inline constexpr std::uint64_t kFnvBasis = 0xcbf29ce484222325ull;

// Element types of counted arrays: their scalar (what finiteness is checked on) and their size.
template <class T>
struct Elem {
  using Scalar = T;
  static constexpr std::size_t kScalars = 1;
};
template <class S, int R, int C, int O, int MR, int MC>
struct Elem<Eigen::Matrix<S, R, C, O, MR, MC>> {
  using Scalar = S;
  static constexpr std::size_t kScalars = static_cast<std::size_t>(R * C);
};

/// Appends fields (little-endian machines only; the reader checks the endianness tag).
struct AssetWriter {
  static constexpr bool kReading = false;
  std::vector<std::byte> bytes;

  void Raw(const void* p, std::size_t n) {
    const auto* b = static_cast<const std::byte*>(p);
    bytes.insert(bytes.end(), b, b + n);
  }
  template <class T>
  void Pod(T& v, const char*) {
    static_assert(std::is_arithmetic_v<T>);
    Raw(&v, sizeof(T));
  }
  void U64(std::size_t& v, const char*) {
    std::uint64_t u = v;
    Raw(&u, 8);
  }
  void Bool(bool& v, const char*) {
    std::uint8_t u = v ? 1 : 0;
    Raw(&u, 1);
  }
  template <class E>
  void Enum(E& v, int, const char*) {
    std::uint8_t u = static_cast<std::uint8_t>(v);
    Raw(&u, 1);
  }
  template <class T>
  void Array(core::Table<T>& v, const char*) {
    static_assert(sizeof(T) == sizeof(typename Elem<T>::Scalar) * Elem<T>::kScalars);
    std::uint64_t n = v.size();
    Raw(&n, 8);
    if (!v.empty()) Raw(v.data(), v.size() * sizeof(T));
  }
  void String(std::string& s, const char*) {
    std::uint32_t n = static_cast<std::uint32_t>(s.size());
    Raw(&n, 4);
    Raw(s.data(), s.size());
  }
  /// Count of a list of structures.
  void Count(std::size_t& n, const char*) { U64(n, nullptr); }
  bool ok() const { return true; }
};

/// Where a reader puts the tables. Reading runs twice over the same bytes: first measuring (no
/// base: the reader checks every field and only adds up the bytes and cleanups the tables need),
/// then placing (every array, list and bound table constructed in the storage block at the same
/// offsets, the Tables viewing them).
struct AssetArena {
  std::byte* base = nullptr;                ///< null while measuring
  core::TableStorage* storage = nullptr;    ///< the block (placing)
  std::size_t used = 0;                     ///< bytes taken so far
  std::size_t cleanups = 0;                 ///< groups of objects that need destroying

  /// Room for n objects of type T (null while measuring).
  template <class T>
  T* Take(std::size_t n) {
    used = (used + alignof(T) - 1) / alignof(T) * alignof(T);
    T* p = base ? reinterpret_cast<T*>(base + used) : nullptr;
    used += n * sizeof(T);
    return p;
  }
  /// n default-constructed objects of type T in the block, destroyed with it (null while measuring).
  template <class T>
  T* Construct(std::size_t n) {
    static_assert(alignof(T) <= core::TableStorage::kAlignment);
    T* p = Take<T>(n);
    if (!std::is_trivially_destructible_v<T>) ++cleanups;
    if (!p) return nullptr;
    for (std::size_t i = 0; i < n; ++i) ::new (static_cast<void*>(p + i)) T();
    storage->Destroys(p, n);
    return p;
  }
};

/// Reads fields from a section's bytes; the first failure sticks (later reads do nothing).
struct AssetReader {
  static constexpr bool kReading = true;
  const std::byte* data = nullptr;
  std::size_t size = 0, at = 0;
  std::string error;  // "field: why"
  AssetArena* arena = nullptr;
  bool placing() const { return arena->base != nullptr; }

  bool ok() const { return error.empty(); }
  std::size_t left() const { return size - at; }
  void Fail(const char* field, const std::string& why) {
    if (error.empty()) error = std::string(field) + ": " + why;
  }
  bool Raw(void* p, std::size_t n, const char* field) {
    if (!ok()) return false;
    if (n > left()) {
      Fail(field, "truncated (needs " + std::to_string(n) + " bytes at section byte " + std::to_string(at) + ", " +
                      std::to_string(left()) + " left)");
      return false;
    }
    if (n) std::memcpy(p, data + at, n);
    at += n;
    return true;
  }
  template <class T>
  void Pod(T& v, const char* field) {
    static_assert(std::is_arithmetic_v<T>);
    T x{};
    if (!Raw(&x, sizeof(T), field)) return;
    if constexpr (std::is_floating_point_v<T>) {
      if (!std::isfinite(x)) return Fail(field, "not a finite number");
    }
    v = x;
  }
  void U64(std::size_t& v, const char* field) {
    std::uint64_t u = 0;
    if (!Raw(&u, 8, field)) return;
    if (u > (1ull << 40)) return Fail(field, "value " + std::to_string(u) + " is too large");
    v = static_cast<std::size_t>(u);
  }
  void Bool(bool& v, const char* field) {
    std::uint8_t u = 0;
    if (!Raw(&u, 1, field)) return;
    if (u > 1) return Fail(field, "not 0 or 1 (" + std::to_string(u) + ")");
    v = u == 1;
  }
  template <class E>
  void Enum(E& v, int max, const char* field) {
    std::uint8_t u = 0;
    if (!Raw(&u, 1, field)) return;
    if (u > max) return Fail(field, "unknown value " + std::to_string(u));
    v = static_cast<E>(u);
  }
  /// A counted array: checked (count against the bytes left, floats finite) while measuring,
  /// copied into the block while placing.
  template <class T>
  void Array(core::Table<T>& v, const char* field) {
    using S = typename Elem<T>::Scalar;
    static_assert(sizeof(T) == sizeof(S) * Elem<T>::kScalars && std::is_trivially_destructible_v<T>);
    std::uint64_t n = 0;
    if (!Raw(&n, 8, field)) return;
    if (n > left() / sizeof(T)) {
      return Fail(field, "count " + std::to_string(n) + " needs more than the " + std::to_string(left()) +
                             " bytes left in the section");
    }
    const std::size_t count = static_cast<std::size_t>(n), bytes = count * sizeof(T);
    const std::byte* from = data + at;
    if (T* p = arena->Take<T>(count)) {
      for (std::size_t i = 0; i < count; ++i) ::new (static_cast<void*>(p + i)) T;  // (no code: scalars, fixed Eigen)
      if (bytes) std::memcpy(static_cast<void*>(p), from, bytes);
      v = core::Table<T>::View(p, count);
    } else if constexpr (std::is_floating_point_v<S>) {
      const std::size_t m = count * Elem<T>::kScalars;
      for (std::size_t i = 0; i < m; ++i) {
        S x;
        std::memcpy(&x, from + i * sizeof(S), sizeof(S));
        if (!std::isfinite(x)) return Fail(field, "value " + std::to_string(i) + " is not a finite number");
      }
    }
    at += bytes;
  }
  void String(std::string& s, const char* field) {
    std::uint32_t n = 0;
    if (!Raw(&n, 4, field)) return;
    if (n > left()) return Fail(field, "length " + std::to_string(n) + " exceeds the section");
    if (placing()) s.assign(reinterpret_cast<const char*>(data + at), n);
    at += n;
  }
  /// Count of a list of structures, each at least `min_bytes` long.
  void Count(std::size_t& n, const char* field, std::size_t min_bytes = 1) {
    std::uint64_t u = 0;
    if (!Raw(&u, 8, field)) return;
    if (u > left() / min_bytes) {
      return Fail(field, "count " + std::to_string(u) + " needs more than the " + std::to_string(left()) +
                             " bytes left in the section");
    }
    n = static_cast<std::size_t>(u);
  }
};

// ---- fixed-size Eigen values as their scalars

template <class A, class S, int R, int C, int O, int MR, int MC>
void Fixed(A& a, Eigen::Matrix<S, R, C, O, MR, MC>& m, const char* field) {
  for (int i = 0; i < R * C; ++i) a.Pod(m.data()[i], field);
}
template <class A>
void Quat(A& a, Eigen::Quaternionf& q, const char* field) {
  a.Pod(q.x(), field);
  a.Pod(q.y(), field);
  a.Pod(q.z(), field);
  a.Pod(q.w(), field);
}
/// A counted list of structures, each visited by `each` (read into the block while placing, into
/// a scratch element while measuring).
template <class A, class T, class F>
void List(A& a, core::Table<T>& v, const char* field, std::size_t min_bytes, F&& each) {
  std::size_t n = v.size();
  if constexpr (A::kReading) a.Count(n, field, min_bytes);
  else a.Count(n, field);
  if (!a.ok()) return;
  if constexpr (A::kReading) {
    if (T* p = a.arena->template Construct<T>(n)) {
      v = core::Table<T>::View(p, n);
      for (std::size_t i = 0; i < n && a.ok(); ++i) each(p[i]);
    } else {
      for (std::size_t i = 0; i < n && a.ok(); ++i) {
        T scratch;
        each(scratch);
      }
    }
  } else {
    for (std::size_t i = 0; i < n && a.ok(); ++i) each(v[i]);
  }
}

// ---- the sections

template <class A>
void IoSkeleton(A& a, RigAsset& x) {
  Rig& r = x.rig;
  a.Array(r.skeleton.parents, "parents");
  List(a, r.skeleton.names, "names", 4, [&](std::string& s) { a.String(s, "names"); });
  List(a, r.skeleton.rest, "rest", 40, [&](Transform& t) {
    Fixed(a, t.translation, "rest");
    Quat(a, t.rotation, "rest");
    Fixed(a, t.scale, "rest");
  });
  a.Array(x.node_of_joint, "node_of_joint");
  a.Array(r.rest_world_from_joint, "rest_world_from_joint");
  a.Array(r.rest_joint_from_world, "rest_joint_from_world");
}

template <class A>
void IoSkin(A& a, RigAsset& x) {
  Rig& r = x.rig;
  a.U64(r.vertex_count, "vertex_count");
  a.Array(r.rest_positions, "rest_positions");
  a.Array(r.rest_normals, "rest_normals");
  a.Array(r.triangles, "triangles");
  List(a, r.primitives, "primitives", 28, [&](RigPrimitive& p) {
    a.String(p.name, "primitives.name");
    a.Pod(p.instance, "primitives.instance");
    a.Pod(p.primitive, "primitives.primitive");
    a.Pod(p.first_vertex, "primitives.first_vertex");
    a.Pod(p.vertex_count, "primitives.vertex_count");
    a.Pod(p.first_triangle, "primitives.first_triangle");
    a.Pod(p.triangle_count, "primitives.triangle_count");
  });
  a.Pod(r.influences, "influences");
  a.Enum(r.skinning, 1, "skinning");
  a.Array(r.skin_joints, "skin_joints");
  a.Array(r.joint_from_bind, "joint_from_bind");
  a.Array(r.skin_vertices, "skin_vertices");
  a.U64(r.skin_direct_count, "skin_direct_count");
  a.Array(r.skin_bind_positions, "skin_bind_positions");
  a.Array(r.skin_bind_normals, "skin_bind_normals");
  a.Array(r.skin_indices, "skin_indices");
  a.Array(r.skin_weights, "skin_weights");
}

template <class A>
void IoDrivers(A& a, RigAsset& x) {
  List(a, x.rig.drivers, "drivers", 5 + 24 + 24, [&](Driver& d) {
    a.Pod(d.joint, "drivers.joint");
    a.Enum(d.measure, 2, "drivers.measure");
    Fixed(a, d.bone_axis, "drivers.bone_axis");
    Fixed(a, d.axis, "drivers.axis");
    a.Array(d.curve.x, "drivers.curve.x");
    a.Array(d.curve.y, "drivers.curve.y");
    a.Array(d.curve.slope, "drivers.curve.slope");
  });
}

template <class A>
void IoPoints(A& a, RigAsset& x) {
  Rig& r = x.rig;
  List(a, r.bones, "bones", 28, [&](RigBone& b) {
    a.Pod(b.joint, "bones.joint");
    Fixed(a, b.rest_head, "bones.rest_head");
    Fixed(a, b.rest_tail, "bones.rest_tail");
  });
  a.Array(r.point_rest, "point_rest");
  a.Array(r.attach_offsets, "attach_offsets");
  a.Array(r.attach_bone, "attach_bone");
  a.Array(r.attach_weight, "attach_weight");
  a.Array(r.point_correction, "point_correction");
  a.Array(r.point_rest_distance, "point_rest_distance");
}

template <class A>
void IoMuscles(A& a, RigAsset& x) {
  Rig& r = x.rig;
  List(a, r.muscles, "muscles", 16, [&](RigMuscle& m) {
    a.String(m.name, "muscles.name");
    a.Pod(m.value, "muscles.value");
    a.Pod(m.driver, "muscles.driver");
    a.Pod(m.basis_offset, "muscles.basis_offset");
  });
  a.Array(r.muscle_basis, "muscle_basis");
}

template <class A>
void IoFfd(A& a, core::FfdBinding& b) {
  core::FfdLattice& l = b.lattice;
  Fixed(a, l.origin, "ffd.lattice.origin");
  Fixed(a, l.axes, "ffd.lattice.axes");
  for (int& d : l.divisions) a.Pod(d, "ffd.lattice.divisions");
  a.Enum(l.basis, 1, "ffd.lattice.basis");
  for (int& d : l.degree) a.Pod(d, "ffd.lattice.degree");
  a.Enum(l.outside, 2, "ffd.lattice.outside");
  a.Pod(l.falloff, "ffd.lattice.falloff");
  a.Array(b.s, "ffd.s");
  a.Array(b.t, "ffd.t");
  a.Array(b.u, "ffd.u");
  a.Array(b.cell, "ffd.cell");
  a.Array(b.order, "ffd.order");
  for (auto& basis : b.basis) a.Array(basis, "ffd.basis");
  a.U64(b.output_count, "ffd.output_count");
}

template <class A>
void IoCage(A& a, core::CageTable& c) {
  a.Array(c.rest_cage_points, "cage.rest_cage_points");
  a.Array(c.rest_points, "cage.rest_points");
  a.Bool(c.dense, "cage.dense");
  a.Array(c.weights, "cage.weights");
  a.Array(c.row_offsets, "cage.row_offsets");
  a.Array(c.columns, "cage.columns");
  // Version 4: the compressed layout (empty arrays for the dense and CSR ones).
  a.Array(c.region_rank, "cage.region_rank");
  a.Array(c.region_offsets, "cage.region_offsets");
  a.Array(c.affine_fit, "cage.affine_fit");
  // Version 5: the int16 encoding of compressed regions (empty arrays for the other layouts).
  a.Array(c.region_quantized, "cage.region_quantized");
  a.Array(c.region_quantized_offsets, "cage.region_quantized_offsets");
  a.Array(c.quantized, "cage.quantized");
}

template <class A>
void IoPolyline(A& a, core::PolylineBinding& p) {
  a.Pod(p.point_count, "polyline.point_count");
  a.Array(p.segments, "polyline.segments");
  a.Array(p.t, "polyline.t");
  a.Array(p.wedge, "polyline.wedge");
  a.Array(p.offsets, "polyline.offsets");
}

/// A shared table: a presence byte, then the table. Read, it lives in the block and the pointer
/// owns nothing (RigLayer's copy makes an owned copy of it).
template <class A, class T, class F>
void SharedTable(A& a, std::shared_ptr<const T>& p, const char* field, F&& io) {
  bool present = p != nullptr;
  a.Bool(present, field);
  if (!a.ok() || !present) return;
  if constexpr (A::kReading) {
    if (T* t = a.arena->template Construct<T>(1)) {
      io(*t);
      p = std::shared_ptr<const T>(std::shared_ptr<const T>(), t);
    } else {
      T scratch;
      io(scratch);
    }
  } else {
    io(const_cast<T&>(*p));
  }
}

template <class A>
void IoLayers(A& a, RigAsset& x) {
  Rig& r = x.rig;
  a.U64(r.layer_buffer_size, "layer_buffer_size");
  List(a, r.layers, "layers", 64, [&](RigLayer& l) {
    a.String(l.name, "layers.name");
    a.Enum(l.kind, 3, "layers.kind");
    a.Pod(l.point_begin, "layers.point_begin");
    a.Pod(l.point_end, "layers.point_end");
    a.Pod(l.muscle_begin, "layers.muscle_begin");
    a.Pod(l.muscle_end, "layers.muscle_end");
    a.Pod(l.secondary.frequency, "layers.secondary.frequency");
    a.Pod(l.secondary.damping_ratio, "layers.secondary.damping_ratio");
    for (float& f : l.secondary.phi) a.Pod(f, "layers.secondary.phi");
    a.Pod(l.secondary.inv_omega2, "layers.secondary.inv_omega2");
    a.Pod(l.carrier, "layers.carrier");
    Fixed(a, l.carrier_from_lattice, "layers.carrier_from_lattice");
    a.Pod(l.output_offset, "layers.output_offset");
    SharedTable(a, l.ffd, "layers.ffd", [&](core::FfdBinding& b) { IoFfd(a, b); });
    SharedTable(a, l.cage, "layers.cage", [&](core::CageTable& c) { IoCage(a, c); });
    SharedTable(a, l.polyline, "layers.polyline", [&](core::PolylineBinding& p) { IoPolyline(a, p); });
  });
}

template <class A>
void IoBlend(A& a, RigAsset& x) {
  RigBlendTable& b = x.rig.blend;
  a.Array(b.vertices, "vertices");
  a.Array(b.offsets, "offsets");
  a.Array(b.slots, "slots");
  a.Array(b.weights, "weights");
  a.Array(b.skin_slot, "skin_slot");
}

template <class A>
void IoContacts(A& a, RigAsset& x) {
  List(a, x.rig.contacts, "contacts", 64, [&](RigContact& c) {
    a.Pod(c.layer, "contacts.layer");
    a.Pod(c.parent_bone, "contacts.parent_bone");
    a.Pod(c.child_bone, "contacts.child_bone");
    a.Bool(c.contact, "contacts.contact");
    a.Bool(c.preserve_volume, "contacts.preserve_volume");
    a.Pod(c.gap, "contacts.gap");
    a.Pod(c.rest_volume, "contacts.rest_volume");
    a.Pod(c.volume_tolerance, "contacts.volume_tolerance");
    a.Pod(c.rest_area, "contacts.rest_area");
    a.Pod(c.rest_radius, "contacts.rest_radius");
    a.Pod(c.rest_bend, "contacts.rest_bend");
    a.Array(c.vertices, "contacts.vertices");
    a.Array(c.side, "contacts.side");
    a.Array(c.bulge, "contacts.bulge");
    a.Array(c.rest_offset, "contacts.rest_offset");
    a.Array(c.triangles, "contacts.triangles");
  });
}

template <class A>
void IoNormals(A& a, RigAsset& x) {
  Rig& r = x.rig;
  a.Array(r.rest_normal_buffer, "rest_normal_buffer");
  a.Array(r.recompute_vertices, "recompute_vertices");
  a.Array(r.recompute_offsets, "recompute_offsets");
  a.Array(r.recompute_triangles, "recompute_triangles");
}

template <class A>
void IoAnimations(A& a, RigAsset& x) {
  a.Array(x.rest_weights, "rest_weights");
  List(a, x.animations, "animations", 20, [&](Animation& an) {
    a.String(an.name, "animations.name");
    a.Pod(an.duration, "animations.duration");
    List(a, an.samplers, "animations.samplers", 21, [&](AnimationSampler& s) {
      a.Enum(s.interpolation, 2, "animations.samplers.interpolation");
      a.Pod(s.components, "animations.samplers.components");
      a.Array(s.times, "animations.samplers.times");
      a.Array(s.values, "animations.samplers.values");
    });
    List(a, an.channels, "animations.channels", 13, [&](AnimationChannel& c) {
      a.Pod(c.sampler, "animations.channels.sampler");
      a.Pod(c.joint, "animations.channels.joint");
      a.Enum(c.path, 3, "animations.channels.path");
      a.Pod(c.weights_offset, "animations.channels.weights_offset");
    });
  });
}

template <class A>
void IoCorrectives(A& a, RigAsset& x) {
  List(a, x.rig.correctives, "correctives", 41, [&](RigCorrective& c) {
    a.Pod(c.layer, "correctives.layer");
    a.Array(c.joints, "correctives.joints");
    a.Enum(c.kernel, 2, "correctives.kernel");
    a.Pod(c.radius, "correctives.radius");
    a.Array(c.centers, "correctives.centers");
    a.Array(c.weights, "correctives.weights");
    a.Array(c.linear, "correctives.linear");
  });
}

/// Section i's fields.
template <class A>
void IoSection(A& a, std::size_t i, RigAsset& x) {
  switch (i) {
    case 0: return IoSkeleton(a, x);
    case 1: return IoSkin(a, x);
    case 2: return IoDrivers(a, x);
    case 3: return IoPoints(a, x);
    case 4: return IoMuscles(a, x);
    case 5: return IoLayers(a, x);
    case 6: return IoBlend(a, x);
    case 7: return IoContacts(a, x);
    case 8: return IoNormals(a, x);
    case 9: return IoAnimations(a, x);
    default: return IoCorrectives(a, x);
  }
}

}  // namespace exo::rig::asset
