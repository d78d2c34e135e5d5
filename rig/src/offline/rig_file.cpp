#include "exo/rig/offline/rig_file.h"

#include <Eigen/Eigenvalues>
#include <nlohmann/json.hpp>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <map>
#include <set>
#include <sstream>

#include "exo/core/ffd.h"
#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/cage_bind.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/spec_node.h"
#include "exo/rig/offline/node_names.h"

namespace exo::rig {

// -------------------------------------------------------------------------------------------------
// SHA-256 (FIPS 180-4, section 6.2)

namespace {

constexpr std::array<std::uint32_t, 64> kSha256K = {
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
    0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
    0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
    0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
    0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
    0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
    0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
    0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2};

std::uint32_t Rotr(std::uint32_t x, int n) { return (x >> n) | (x << (32 - n)); }

void Sha256Block(std::array<std::uint32_t, 8>& h, const unsigned char* p) {
  std::uint32_t w[64];
  for (int t = 0; t < 16; ++t)
    w[t] = (std::uint32_t(p[4 * t]) << 24) | (std::uint32_t(p[4 * t + 1]) << 16) | (std::uint32_t(p[4 * t + 2]) << 8) |
           std::uint32_t(p[4 * t + 3]);
  for (int t = 16; t < 64; ++t) {
    const std::uint32_t s0 = Rotr(w[t - 15], 7) ^ Rotr(w[t - 15], 18) ^ (w[t - 15] >> 3);
    const std::uint32_t s1 = Rotr(w[t - 2], 17) ^ Rotr(w[t - 2], 19) ^ (w[t - 2] >> 10);
    w[t] = w[t - 16] + s0 + w[t - 7] + s1;
  }
  std::uint32_t a = h[0], b = h[1], c = h[2], d = h[3], e = h[4], f = h[5], g = h[6], k = h[7];
  for (int t = 0; t < 64; ++t) {
    const std::uint32_t t1 = k + (Rotr(e, 6) ^ Rotr(e, 11) ^ Rotr(e, 25)) + ((e & f) ^ (~e & g)) + kSha256K[static_cast<std::size_t>(t)] + w[t];
    const std::uint32_t t2 = (Rotr(a, 2) ^ Rotr(a, 13) ^ Rotr(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
    k = g;
    g = f;
    f = e;
    e = d + t1;
    d = c;
    c = b;
    b = a;
    a = t1 + t2;
  }
  h[0] += a; h[1] += b; h[2] += c; h[3] += d; h[4] += e; h[5] += f; h[6] += g; h[7] += k;
}

}  // namespace

std::string Sha256Hex(std::string_view bytes) {
  std::array<std::uint32_t, 8> h = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                                    0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
  const auto* data = reinterpret_cast<const unsigned char*>(bytes.data());
  const std::size_t n = bytes.size();
  std::size_t i = 0;
  for (; i + 64 <= n; i += 64) Sha256Block(h, data + i);
  // The padding: 0x80, zeros, the bit length as 64-bit big-endian; one or two blocks.
  unsigned char tail[128] = {};
  const std::size_t rest = n - i;
  if (rest) std::memcpy(tail, data + i, rest);
  tail[rest] = 0x80;
  const std::size_t blocks = rest + 1 + 8 <= 64 ? 1 : 2;
  const std::uint64_t bits = static_cast<std::uint64_t>(n) * 8u;
  for (int b = 0; b < 8; ++b) tail[blocks * 64 - 1 - static_cast<std::size_t>(b)] = static_cast<unsigned char>(bits >> (8 * b));
  for (std::size_t b = 0; b < blocks; ++b) Sha256Block(h, tail + 64 * b);
  static const char* kHex = "0123456789abcdef";
  std::string out;
  for (std::uint32_t x : h)
    for (int s = 28; s >= 0; s -= 4) out.push_back(kHex[(x >> s) & 0xf]);
  return out;
}

std::string Sha256FileHex(const std::filesystem::path& file) { return Sha256Hex(core::ReadFile(file)); }

// -------------------------------------------------------------------------------------------------
// Writing

namespace {

using OJson = nlohmann::ordered_json;

const char* MeasureName(DriverMeasure m) {
  switch (m) {
    case DriverMeasure::kBend: return "bend";
    case DriverMeasure::kSwing: return "swing";
    case DriverMeasure::kTwist: return "twist";
  }
  return "bend";
}

OJson Vec(const Eigen::Vector3d& v) { return OJson::array({v.x(), v.y(), v.z()}); }
OJson Vec(const Eigen::Vector3f& v) {
  return OJson::array({static_cast<double>(v.x()), static_cast<double>(v.y()), static_cast<double>(v.z())});
}

OJson Points(const std::vector<Eigen::Vector3d>& p) {
  OJson a = OJson::array();
  for (const auto& v : p) a.push_back(Vec(v));
  return a;
}

OJson DriverJson(const DriverDef& d) {
  OJson j = OJson::object();
  if (!d.joint.empty()) j["joint"] = d.joint;
  j["measure"] = MeasureName(d.measure);
  if (d.axis) j["axis"] = Vec(*d.axis);
  OJson curve = OJson::array();
  for (std::size_t i = 0; i < d.curve_x.size() && i < d.curve_y.size(); ++i) curve.push_back(OJson::array({d.curve_x[i], d.curve_y[i]}));
  j["curve"] = curve;
  return j;
}

OJson LatticeJson(const LatticeBox& b) {
  OJson j = OJson::object();
  j["origin"] = Vec(b.origin);
  j["axes"] = OJson::array({Vec(Eigen::Vector3d(b.axes.col(0))), Vec(Eigen::Vector3d(b.axes.col(1))), Vec(Eigen::Vector3d(b.axes.col(2)))});
  j["divisions"] = OJson::array({b.divisions[0], b.divisions[1], b.divisions[2]});
  j["degree"] = OJson::array({b.degree[0], b.degree[1], b.degree[2]});
  return j;
}

OJson CageJson(const core::Cage& c) {
  OJson j = OJson::object();
  OJson pos = OJson::array();
  for (Eigen::Index v = 0; v < c.mesh.positions.rows(); ++v) pos.push_back(Vec(Eigen::Vector3f(c.mesh.positions.row(v).transpose())));
  j["positions"] = pos;
  OJson faces = OJson::array();
  for (std::int32_t f = 0; f < c.mesh.face_count(); ++f) {
    OJson face = OJson::array();
    for (std::int32_t v : c.mesh.face(f)) face.push_back(v);
    faces.push_back(face);
  }
  j["faces"] = faces;
  if (!c.creases.empty()) {
    OJson cr = OJson::array();
    for (const auto& e : c.creases) cr.push_back(OJson{{"edge", OJson::array({e.a, e.b})}, {"sharpness", static_cast<double>(e.sharpness)}});
    j["creases"] = cr;
  }
  if (!c.corners.empty()) {
    OJson co = OJson::array();
    for (const auto& e : c.corners) co.push_back(OJson{{"vertex", e.vertex}, {"sharpness", static_cast<double>(e.sharpness)}});
    j["corners"] = co;
  }
  return j;
}

bool IsLattice(LayerDefKind k) { return k == LayerDefKind::kJointLattice || k == LayerDefKind::kBoneLattice; }

OJson LayerJson(const LayerDef& l) {
  OJson j = OJson::object();
  if (!l.name.empty()) j["name"] = l.name;
  j["kind"] = ToString(l.kind);
  if (!l.enabled) j["enabled"] = false;
  const bool lattice = IsLattice(l.kind);
  if (lattice || l.kind == LayerDefKind::kTravelling) {
    j["joint"] = l.joint;
    if (lattice && !l.end_joint.empty()) j["end_joint"] = l.end_joint;
    j["lattice"] = LatticeJson(l.lattice);
  }
  if (l.kind == LayerDefKind::kJointLattice) {
    j["blend_start"] = l.blend_start;
    j["blend_end"] = l.blend_end;
  }
  if (l.kind == LayerDefKind::kBoneLattice) {
    j["length_in"] = l.length_in;
    j["length_out"] = l.length_out;
  }
  if (l.kind == LayerDefKind::kCage) {
    if (!l.joint.empty()) j["joint"] = l.joint;
    j["cage"] = CageJson(l.cage);
    j["level"] = l.cage_level;
    if (l.cage_tolerance > 0.0) j["tolerance"] = l.cage_tolerance;
  }
  if (l.kind == LayerDefKind::kPolyline) {
    j["chain"] = l.chain;
    j["polyline_radius"] = l.polyline_radius;
  }
  if (l.kind == LayerDefKind::kJointLattice) {
    j["contact"] = l.contact;
    j["preserve_volume"] = l.preserve_volume;
    j["volume_tolerance"] = l.volume_tolerance;
  }
  j["margin"] = l.margin;
  if ((lattice || l.kind == LayerDefKind::kCage) && l.correction) j["correction"] = *l.correction;
  if (lattice && !l.muscles.empty()) {
    OJson m = OJson::array();
    for (const MuscleDef& md : l.muscles) m.push_back(OJson{{"name", md.name}, {"value", md.value}, {"driver", DriverJson(md.driver)}});
    j["muscles"] = m;
  }
  if (l.secondary.frequency != SecondaryDef{}.frequency || l.secondary.damping_ratio != SecondaryDef{}.damping_ratio)
    j["secondary"] = OJson{{"frequency", l.secondary.frequency}, {"damping_ratio", l.secondary.damping_ratio}};
  if ((lattice || l.kind == LayerDefKind::kCage) && !l.point_offsets.empty()) j["point_offsets"] = Points(l.point_offsets);
  if ((lattice || l.kind == LayerDefKind::kCage) && !l.attachments.empty()) {
    OJson a = OJson::array();
    for (const auto& list : l.attachments) {
      OJson entry = OJson::array();
      for (const auto& [name, w] : list) entry.push_back(OJson::array({name, w}));
      a.push_back(entry);
    }
    j["attachments"] = a;
  }
  if (l.kind == LayerDefKind::kTravelling && !l.displacements.empty()) j["displacements"] = Points(l.displacements);
  return j;
}

// JSON text with arrays of scalars (and arrays of short arrays of scalars) on one line.
bool Scalar(const OJson& j) { return !j.is_array() && !j.is_object(); }
bool Flat(const OJson& j) {
  if (!j.is_array()) return false;
  for (const auto& e : j)
    if (!Scalar(e)) return false;
  return true;
}
void Emit(const OJson& j, int indent, std::string& out) {
  const std::string pad(static_cast<std::size_t>(indent), ' '), inner(static_cast<std::size_t>(indent + 2), ' ');
  if (Scalar(j)) {
    out += j.dump();
    return;
  }
  if (j.empty()) {
    out += j.is_array() ? "[]" : "{}";
    return;
  }
  if (Flat(j)) {
    out += "[";
    for (std::size_t i = 0; i < j.size(); ++i) out += (i ? ", " : "") + j[i].dump();
    out += "]";
    return;
  }
  // Short arrays of arrays (axes, curves, attachment lists) on one line too.
  if (j.is_array()) {
    std::string line = "[";
    bool inline_ok = true;
    for (std::size_t i = 0; i < j.size() && inline_ok; ++i) {
      inline_ok = Flat(j[i]) || Scalar(j[i]);
      if (inline_ok) {
        line += i ? ", " : "";
        Emit(j[i], 0, line);
      }
    }
    if (inline_ok && line.size() < 90) {
      out += line + "]";
      return;
    }
  }
  out += j.is_array() ? "[\n" : "{\n";
  std::size_t i = 0;
  if (j.is_array()) {
    for (const auto& e : j) {
      out += inner;
      Emit(e, indent + 2, out);
      out += ++i < j.size() ? ",\n" : "\n";
    }
    out += pad + "]";
  } else {
    for (auto it = j.begin(); it != j.end(); ++it) {
      out += inner + OJson(it.key()).dump() + ": ";
      Emit(it.value(), indent + 2, out);
      out += ++i < j.size() ? ",\n" : "\n";
    }
    out += pad + "}";
  }
}

}  // namespace

std::string LayerDefinitionToJson(const LayerDef& layer) { return LayerJson(layer).dump(); }

std::string RigDefinitionToJson(const RigDefinition& d) {
  OJson j = OJson::object();
  j["schema_version"] = d.schema_version;
  j["character"] = d.character.generic_string();
  j["character_sha256"] = d.character_sha256;
  j["skinning"] = ToString(d.skinning);
  OJson layers = OJson::array();
  for (const LayerDef& l : d.layers) layers.push_back(LayerJson(l));
  j["layers"] = layers;
  if (!d.correctives.empty()) {
    OJson cs = OJson::array();
    for (const CorrectiveDef& c : d.correctives) {
      OJson o = OJson::object();
      o["layer"] = c.layer;
      o["joints"] = c.joints;
      o["features"] = c.features;
      OJson offsets = OJson::array();
      for (const auto& example : c.offsets) offsets.push_back(Points(example));
      o["offsets"] = offsets;
      if (c.kernel != RbfKernel::kLinear) o["kernel"] = ToString(c.kernel);
      if (c.kernel == RbfKernel::kGaussian) o["radius"] = c.radius;
      cs.push_back(o);
    }
    j["correctives"] = cs;
  }
  std::string out;
  Emit(j, 0, out);
  out += "\n";
  return out;
}

void WriteRigFile(const std::filesystem::path& file, const RigDefinition& definition) {
  core::WriteFileAtomically(file, RigDefinitionToJson(definition));
}

// -------------------------------------------------------------------------------------------------
// Reading

namespace {

using core::SpecNode;

int ControlPoints(const LatticeBox& b) { return (b.divisions[0] + 1) * (b.divisions[1] + 1) * (b.divisions[2] + 1); }

std::array<int, 3> Ints3(const SpecNode& n) {
  if (n.ArraySize() != 3) n.Fail("expected an array of 3 integers, got " + std::to_string(n.ArraySize()) + " elements");
  std::array<int, 3> out{};
  for (std::size_t i = 0; i < 3; ++i) {
    const long long v = n.At(i).Integer();
    if (v < 1 || v > 64) n.At(i).Fail("must be in 1..64");
    out[i] = static_cast<int>(v);
  }
  return out;
}

double InRange(const SpecNode& n, double lo, double hi, bool open_lo, const char* what) {
  const double v = n.Number();
  if (!(open_lo ? v > lo : v >= lo) || !(v <= hi)) n.Fail(std::string("must be in ") + what + ", got " + n.json().dump());
  return v;
}

std::vector<Eigen::Vector3d> PointList(const SpecNode& n, std::size_t expected, const char* what) {
  const std::size_t count = n.ArraySize();
  if (count != expected)
    n.Fail("expected " + std::to_string(expected) + " " + what + " (one per control point), got " + std::to_string(count));
  std::vector<Eigen::Vector3d> out;
  for (std::size_t i = 0; i < count; ++i) out.push_back(n.At(i).Vec3());
  return out;
}

DriverDef ReadDriver(const SpecNode& n) {
  n.ExpectObject();
  DriverDef d;
  if (auto j = n.Find("joint")) d.joint = j->String();
  const std::string m = n.Choice("measure", {"bend", "swing", "twist"}, "bend");
  d.measure = m == "swing" ? DriverMeasure::kSwing : m == "twist" ? DriverMeasure::kTwist : DriverMeasure::kBend;
  if (auto a = n.Find("axis")) {
    const Eigen::Vector3d v = a->Vec3();
    if (!(v.norm() > 0)) a->Fail("the axis must not be zero");
    d.axis = v;
  }
  if (auto c = n.Find("curve")) {
    d.curve_x.clear();
    d.curve_y.clear();
    const std::size_t keys = c->ArraySize();
    if (keys == 0) c->Fail("a curve needs at least one key");
    for (std::size_t i = 0; i < keys; ++i) {
      const auto k = c->At(i).Numbers(2);
      if (i > 0 && !(k[0] > d.curve_x.back())) c->At(i).Fail("key angles must increase");
      d.curve_x.push_back(k[0]);
      d.curve_y.push_back(k[1]);
    }
  }
  n.Finish();
  return d;
}

LatticeBox ReadLattice(const SpecNode& n) {
  n.ExpectObject();
  LatticeBox b;
  b.origin = n["origin"].Vec3();
  const SpecNode axes = n["axes"];
  if (axes.ArraySize() != 3) axes.Fail("expected 3 axes (S, T, U), got " + std::to_string(axes.ArraySize()));
  for (std::size_t a = 0; a < 3; ++a) b.axes.col(static_cast<Eigen::Index>(a)) = axes.At(a).Vec3();
  if (auto d = n.Find("divisions")) b.divisions = Ints3(*d);
  if (auto d = n.Find("degree")) b.degree = Ints3(*d);
  n.Finish();
  core::FfdLattice lattice;
  lattice.origin = b.origin.cast<float>();
  lattice.axes = b.axes.cast<float>();
  lattice.divisions = b.divisions;
  lattice.degree = b.degree;
  lattice.basis = core::FfdBasis::kBSpline;
  std::string why;
  if (!lattice.IsValid(&why)) n.Fail(why);
  return b;
}

core::Cage ReadCage(const SpecNode& n) {
  n.ExpectObject();
  core::Cage cage;
  cage.name = n.file().string() + ": " + n.path();
  const SpecNode pos = n["positions"];
  const std::size_t nv = pos.ArraySize();
  cage.mesh.positions.resize(static_cast<Eigen::Index>(nv), 3);
  for (std::size_t v = 0; v < nv; ++v) cage.mesh.positions.row(static_cast<Eigen::Index>(v)) = pos.At(v).Vec3().cast<float>().transpose();
  const SpecNode faces = n["faces"];
  for (std::size_t f = 0; f < faces.ArraySize(); ++f) {
    const SpecNode face = faces.At(f);
    std::vector<std::int32_t> corners;
    for (std::size_t c = 0; c < face.ArraySize(); ++c) {
      const long long v = face.At(c).Integer();
      if (v < 0 || v >= static_cast<long long>(nv)) face.At(c).Fail("vertex index out of range (" + std::to_string(nv) + " positions)");
      corners.push_back(static_cast<std::int32_t>(v));
    }
    if (corners.size() < 3) face.Fail("a face needs at least 3 vertices");
    cage.mesh.AddFace(corners);
  }
  if (auto cr = n.Find("creases"))
    for (std::size_t i = 0; i < cr->ArraySize(); ++i) {
      const SpecNode e = cr->At(i);
      e.ExpectObject();
      const SpecNode edge = e["edge"];
      if (edge.ArraySize() != 2) edge.Fail("expected 2 vertex indices");
      core::Cage::Crease c;
      c.a = static_cast<std::int32_t>(edge.At(0).Integer());
      c.b = static_cast<std::int32_t>(edge.At(1).Integer());
      c.sharpness = static_cast<float>(e["sharpness"].Number());
      e.Finish();
      cage.creases.push_back(c);
    }
  if (auto co = n.Find("corners"))
    for (std::size_t i = 0; i < co->ArraySize(); ++i) {
      const SpecNode e = co->At(i);
      e.ExpectObject();
      core::Cage::Corner c;
      c.vertex = static_cast<std::int32_t>(e["vertex"].Integer());
      c.sharpness = static_cast<float>(e["sharpness"].Number());
      e.Finish();
      cage.corners.push_back(c);
    }
  n.Finish();
  // Closed, manifold, oriented; the error names "file: layers[i].cage".
  if (std::string why; !cage.IsValid(&why)) throw core::InputError(cage.name + ": " + why);
  cage.name.clear();         // BuildRig names it again
  return cage;
}

const std::set<std::string>& MusclesOf(LayerDefKind k) {
  static const std::set<std::string> kJoint{"creasing", "rounding", "length_in", "length_out", "width_left", "width_right"};
  static const std::set<std::string> kBone{"bicep", "tricep", "width_left", "width_right"};
  return k == LayerDefKind::kJointLattice ? kJoint : kBone;
}

// The fields each layer kind has (besides name, kind, enabled, margin, secondary).
const std::set<std::string>& FieldsOf(LayerDefKind k) {
  static const std::map<LayerDefKind, std::set<std::string>> kFields = {
      {LayerDefKind::kJointLattice, {"joint", "end_joint", "lattice", "blend_start", "blend_end", "contact", "preserve_volume", "volume_tolerance", "correction", "muscles", "point_offsets", "attachments"}},
      {LayerDefKind::kBoneLattice, {"joint", "end_joint", "lattice", "length_in", "length_out", "correction", "muscles", "point_offsets", "attachments"}},
      {LayerDefKind::kCage, {"joint", "cage", "level", "tolerance", "correction", "point_offsets", "attachments"}},
      {LayerDefKind::kPolyline, {"chain", "polyline_radius"}},
      {LayerDefKind::kTravelling, {"joint", "lattice", "displacements"}},
  };
  return kFields.at(k);
}

LayerDef ReadLayer(const SpecNode& n) {
  n.ExpectObject();
  LayerDef l;
  if (auto name = n.Find("name")) l.name = name->String();
  const std::string kind = n["kind"].Choice({"joint_lattice", "bone_lattice", "cage", "polyline", "travelling_lattice"});
  for (LayerDefKind k : {LayerDefKind::kJointLattice, LayerDefKind::kBoneLattice, LayerDefKind::kCage, LayerDefKind::kPolyline,
                         LayerDefKind::kTravelling})
    if (kind == ToString(k)) l.kind = k;
  // A field of another kind is a mistake, not a field to ignore.
  static const std::set<std::string> kCommon{"name", "kind", "enabled", "margin", "secondary"};
  const std::set<std::string>& fields = FieldsOf(l.kind);
  for (auto it = n.json().begin(); it != n.json().end(); ++it)
    if (!kCommon.count(it.key()) && !fields.count(it.key())) {
      static const std::set<std::string> kAll{"joint", "end_joint", "lattice", "blend_start", "blend_end", "length_in", "length_out",
                                              "correction", "muscles", "point_offsets", "attachments", "cage", "level", "tolerance", "chain",
                                              "polyline_radius", "displacements", "contact", "preserve_volume"};
      n.FailAt("." + it.key(), kAll.count(it.key()) ? "not a field of a " + kind + " layer" : std::string("unknown field"));
    }
  l.enabled = n.Bool("enabled", true);
  if (auto m = n.Find("margin")) l.margin = InRange(*m, 0.0, 0.5, true, "(0, 0.5]");
  if (auto s = n.Find("secondary")) {
    s->ExpectObject();
    if (auto f = s->Find("frequency")) l.secondary.frequency = InRange(*f, 0.0, 1e6, false, "[0, 1e6] Hz");
    if (auto z = s->Find("damping_ratio")) l.secondary.damping_ratio = InRange(*z, 0.0, 1e6, false, "[0, 1e6]");
    s->Finish();
  }
  std::size_t points = 0;
  if (fields.count("joint")) {
    if (l.kind == LayerDefKind::kCage) {
      if (auto j = n.Find("joint")) l.joint = j->String();
    } else {
      l.joint = n["joint"].String();
    }
  }
  if (auto e = n.Find("end_joint")) l.end_joint = e->String();
  if (fields.count("lattice")) {
    l.lattice = ReadLattice(n["lattice"]);
    points = static_cast<std::size_t>(ControlPoints(l.lattice));
  }
  if (auto b = n.Find("blend_start")) l.blend_start = InRange(*b, 0.0, 1.0, false, "[0, 1]");
  if (auto b = n.Find("blend_end")) l.blend_end = InRange(*b, 0.0, 1.0, false, "[0, 1]");
  if (l.kind == LayerDefKind::kJointLattice && !(l.blend_end > l.blend_start))
    n.FailAt(".blend_end", "must be greater than blend_start");
  l.contact = n.Bool("contact", true);
  l.preserve_volume = n.Bool("preserve_volume", true);
  if (auto t = n.Find("volume_tolerance")) l.volume_tolerance = InRange(*t, 0.0, 0.5, false, "[0, 0.5]");
  if (auto b = n.Find("length_in")) l.length_in = InRange(*b, 0.0, 1.0, false, "[0, 1)");
  if (auto b = n.Find("length_out")) l.length_out = InRange(*b, 0.0, 1.0, false, "[0, 1)");
  if (l.kind == LayerDefKind::kBoneLattice && !(l.length_in + l.length_out < 1.0))
    n.FailAt(".length_out", "length_in + length_out must be below 1");
  if (fields.count("cage")) {
    l.cage = ReadCage(n["cage"]);
    points = static_cast<std::size_t>(l.cage.mesh.vertex_count());
  }
  if (auto v = n.Find("level")) {
    const long long level = v->Integer();
    if (level < 0 || level > 6) v->Fail("must be 0..6");
    l.cage_level = static_cast<int>(level);
  }
  if (auto t = n.Find("tolerance")) l.cage_tolerance = InRange(*t, 0.0, 0.5, false, "[0, 0.5]");
  if (fields.count("chain")) {
    const SpecNode c = n["chain"];
    for (std::size_t i = 0; i < c.ArraySize(); ++i) l.chain.push_back(c.At(i).String());
    if (l.chain.size() < 2) c.Fail("a polyline needs at least 2 joints");
  }
  if (auto r = n.Find("polyline_radius")) l.polyline_radius = InRange(*r, 0.0, 1e30, false, "[0, ∞)");
  if (auto c = n.Find("correction")) l.correction = InRange(*c, 0.0, 1.0, false, "[0, 1]");
  if (auto ms = n.Find("muscles"))
    for (std::size_t i = 0; i < ms->ArraySize(); ++i) {
      const SpecNode m = ms->At(i);
      m.ExpectObject();
      MuscleDef md;
      md.name = m["name"].String();
      const auto& allowed = MusclesOf(l.kind);
      if (!allowed.count(md.name)) {
        std::string list;
        for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
        m["name"].Fail("unknown muscle \"" + md.name + "\" for a " + kind + " (one of " + list + ")");
      }
      md.value = m.Number("value", 0.0);
      if (auto d = m.Find("driver")) md.driver = ReadDriver(*d);
      m.Finish();
      l.muscles.push_back(std::move(md));
    }
  if (auto o = n.Find("point_offsets")) l.point_offsets = PointList(*o, points, "offsets");
  if (auto d = n.Find("displacements")) l.displacements = PointList(*d, points, "displacements");
  if (auto a = n.Find("attachments")) {
    if (a->ArraySize() != points)
      a->Fail("expected " + std::to_string(points) + " lists (one per control point), got " + std::to_string(a->ArraySize()));
    for (std::size_t k = 0; k < points; ++k) {
      const SpecNode list = a->At(k);
      std::vector<std::pair<std::string, double>> entries;
      double sum = 0.0;
      if (list.ArraySize() == 0) list.Fail("a control point needs at least one bone");
      for (std::size_t e = 0; e < list.ArraySize(); ++e) {
        const SpecNode entry = list.At(e);
        if (entry.ArraySize() != 2) entry.Fail("expected [\"joint\", weight]");
        const std::string name = entry.At(0).String();
        const double w = InRange(entry.At(1), 0.0, 1.0, false, "[0, 1]");
        sum += w;
        entries.push_back({name, w});
      }
      if (std::abs(sum - 1.0) > 1e-4) list.Fail("weights sum to " + std::to_string(sum) + ", not 1");
      l.attachments.push_back(std::move(entries));
    }
  }
  n.Finish();
  return l;
}

std::size_t LayerPoints(const LayerDef& l) {
  switch (l.kind) {
    case LayerDefKind::kCage: return static_cast<std::size_t>(l.cage.mesh.vertex_count());
    case LayerDefKind::kPolyline: return l.chain.size();
    default: return static_cast<std::size_t>(ControlPoints(l.lattice));
  }
}

}  // namespace

RigDefinition ParseRigDefinition(std::string_view text, const std::string& source) {
  const SpecNode root = core::ParseSpecText(text, source);
  root.ExpectObject();
  RigDefinition d;
  d.source = source;
  const SpecNode version = root["schema_version"];
  d.schema_version = static_cast<int>(version.Integer());
  if (d.schema_version != kRigSchemaVersion)
    version.Fail("unsupported version " + version.json().dump() + " (this build reads " + std::to_string(kRigSchemaVersion) + ")");
  {
    const SpecNode c = root["character"];
    d.character = std::filesystem::path(c.String());
    if (d.character.empty()) c.Fail("empty path");
  }
  {
    const SpecNode h = root["character_sha256"];
    d.character_sha256 = h.String();
    bool hex = d.character_sha256.size() == 64;
    for (char ch : d.character_sha256) hex = hex && ((ch >= '0' && ch <= '9') || (ch >= 'a' && ch <= 'f'));
    if (!hex) h.Fail("expected 64 lowercase hex digits");
  }
  d.skinning = root.Choice("skinning", {"lbs", "dqs"}, "lbs") == "dqs" ? SkinningMethod::kDualQuaternion : SkinningMethod::kLinear;
  std::map<std::string, std::size_t> names;
  if (auto layers = root.Find("layers"))
    for (std::size_t i = 0; i < layers->ArraySize(); ++i) {
      LayerDef l = ReadLayer(layers->At(i));
      if (!l.name.empty() && !names.emplace(l.name, i).second)
        layers->At(i)["name"].Fail("\"" + l.name + "\" is also the name of layers[" + std::to_string(names[l.name]) + "]");
      d.layers.push_back(std::move(l));
    }
  if (auto cs = root.Find("correctives"))
    for (std::size_t i = 0; i < cs->ArraySize(); ++i) {
      const SpecNode n = cs->At(i);
      n.ExpectObject();
      CorrectiveDef c;
      const SpecNode layer = n["layer"];
      c.layer = layer.String();
      auto it = names.find(c.layer);
      if (it == names.end()) layer.Fail("no layer named \"" + c.layer + "\"");
      const std::size_t points = LayerPoints(d.layers[it->second]);
      const SpecNode joints = n["joints"];
      for (std::size_t k = 0; k < joints.ArraySize(); ++k) c.joints.push_back(joints.At(k).String());
      if (c.joints.empty()) joints.Fail("a corrective needs at least one joint");
      const SpecNode features = n["features"];
      for (std::size_t e = 0; e < features.ArraySize(); ++e) c.features.push_back(features.At(e).Numbers(3 * c.joints.size()));
      const SpecNode offsets = n["offsets"];
      if (offsets.ArraySize() != c.features.size())
        offsets.Fail("expected " + std::to_string(c.features.size()) + " examples (one per feature vector), got " +
                     std::to_string(offsets.ArraySize()));
      for (std::size_t e = 0; e < offsets.ArraySize(); ++e) c.offsets.push_back(PointList(offsets.At(e), points, "offsets"));
      const std::string kernel = n.Choice("kernel", {"linear", "cubic", "gaussian"}, "linear");
      c.kernel = kernel == "cubic" ? RbfKernel::kCubic : kernel == "gaussian" ? RbfKernel::kGaussian : RbfKernel::kLinear;
      if (auto r = n.Find("radius")) c.radius = InRange(*r, 0.0, 1e30, true, "a positive number");
      n.Finish();
      d.correctives.push_back(std::move(c));
    }
  root.Finish();
  return d;
}

RigDefinition ReadRigFile(const std::filesystem::path& file) {
  return ParseRigDefinition(core::ReadFile(file), file.string());
}

std::filesystem::path RigCharacterPath(const std::filesystem::path& rig_file, const RigDefinition& definition) {
  if (definition.character.is_absolute()) return definition.character;
  return rig_file.parent_path() / definition.character;
}

void CheckRigJoints(const RigDefinition& d, const Scene& scene) {
  const NodeNames nodes(scene);
  auto check = [&](const std::string& path, const std::string& name) {
    if (std::string why; nodes.Find(name, &why) < 0)
      throw core::InputError((d.source.empty() ? std::string("rig") : d.source) + ": " + path + ": " + why);
  };
  for (std::size_t i = 0; i < d.layers.size(); ++i) {
    const LayerDef& l = d.layers[i];
    const std::string p = "layers[" + std::to_string(i) + "]";
    if (!l.joint.empty() || IsLattice(l.kind) || l.kind == LayerDefKind::kTravelling) check(p + ".joint", l.joint);
    if (!l.end_joint.empty()) check(p + ".end_joint", l.end_joint);
    for (std::size_t k = 0; k < l.chain.size(); ++k) check(p + ".chain[" + std::to_string(k) + "]", l.chain[k]);
    for (std::size_t k = 0; k < l.attachments.size(); ++k)
      for (std::size_t e = 0; e < l.attachments[k].size(); ++e)
        check(p + ".attachments[" + std::to_string(k) + "][" + std::to_string(e) + "]", l.attachments[k][e].first);
    for (std::size_t m = 0; m < l.muscles.size(); ++m)
      if (!l.muscles[m].driver.joint.empty())
        check(p + ".muscles[" + std::to_string(m) + "].driver.joint", l.muscles[m].driver.joint);
  }
  for (std::size_t i = 0; i < d.correctives.size(); ++i)
    for (std::size_t k = 0; k < d.correctives[i].joints.size(); ++k)
      check("correctives[" + std::to_string(i) + "].joints[" + std::to_string(k) + "]", d.correctives[i].joints[k]);
}

LoadedRig LoadRigFile(const std::filesystem::path& file, const RigFileOptions& options, core::TaskRunner& runner) {
  LoadedRig out;
  out.definition = ReadRigFile(file);
  const std::filesystem::path character = options.character.empty() ? RigCharacterPath(file, out.definition) : options.character;
  const std::string sha = Sha256FileHex(character);
  if (sha != out.definition.character_sha256) {
    const std::string what = file.string() + ": character_sha256: " + character.string() + " is not the character the rig was made for (its SHA-256 is " +
                             sha + ", the rig names " + out.definition.character_sha256 + ")";
    if (!options.allow_changed_character) throw core::InputError(what + "; --allow-changed-character binds it anyway");
    out.warnings.push_back(what + "; bound anyway (--allow-changed-character)");
  }
  out.character = LoadGltf(character);
  out.warnings.insert(out.warnings.end(), out.character.warnings.begin(), out.character.warnings.end());
  CheckRigJoints(out.definition, out.character.scene);
  out.rig = BuildRig(out.character.scene, out.definition, RigBuildOptions{}, runner, &out.summary);
  return out;
}

}  // namespace exo::rig

// -------------------------------------------------------------------------------------------------
// The automatic rig

namespace exo::rig {

namespace {

struct InitSkin {
  std::vector<core::Vec3f> positions;                               // #V rest world
  std::vector<std::vector<std::pair<std::int32_t, float>>> weights;  // #V (joint, weight), merged
};

InitSkin GatherInitSkin(const Scene& scene) {
  InitSkin s;
  s.positions = GatherRigSkin(scene).rest_positions;
  for (const MeshInstance& inst : scene.instances)
    for (const Primitive& prim : scene.meshes[static_cast<std::size_t>(inst.mesh)].primitives) {
      const bool skinned = inst.skin >= 0 && prim.influences > 0;
      const std::size_t n = static_cast<std::size_t>(prim.vertex_count()), k = static_cast<std::size_t>(prim.influences);
      for (std::size_t v = 0; v < n; ++v) {
        std::map<std::int32_t, float> w;
        if (skinned) {
          const Skin& skin = scene.skins[static_cast<std::size_t>(inst.skin)];
          for (std::size_t c = 0; c < k; ++c) {
            const std::size_t li = std::min<std::size_t>(prim.joints[v * k + c], skin.joints.size() - 1);
            if (prim.weights[v * k + c] > 0.0f) w[skin.joints[li]] += prim.weights[v * k + c];
          }
        } else {
          w[inst.joint] = 1.0f;
        }
        s.weights.emplace_back(w.begin(), w.end());
      }
    }
  return s;
}

float WeightOn(const std::vector<std::pair<std::int32_t, float>>& w, std::int32_t a, std::int32_t b = -1) {
  float x = 0.0f;
  for (const auto& [j, v] : w)
    if (j == a || j == b) x += v;
  return x;
}

// A unit vector perpendicular to `d`: `hint` made perpendicular when it is usable, else the world
// axis least aligned with d.
Eigen::Vector3d Perpendicular(const Eigen::Vector3d& d, const Eigen::Vector3d& hint) {
  Eigen::Vector3d s = hint - hint.dot(d) * d;
  if (s.norm() > 1e-3 * std::max(1.0, hint.norm())) return s.normalized();
  Eigen::Index axis = 0;
  d.cwiseAbs().minCoeff(&axis);
  s = Eigen::Vector3d::Unit(axis);
  return (s - s.dot(d) * d).normalized();
}

// An oriented box around `points` along `d` over [lo, hi] (U), S and T from the points' extents
// across with a margin; divisions from the spacing of the points. False when too few points.
bool FitBox(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& head, const Eigen::Vector3d& d,
            const Eigen::Vector3d& s_hint, double lo, double hi, std::size_t min_points, int min_along, LatticeBox& box) {
  if (points.size() < min_points || !(hi > lo)) return false;
  const Eigen::Vector3d S = Perpendicular(d, s_hint), T = d.cross(S);
  double smin = 1e300, smax = -1e300, tmin = 1e300, tmax = -1e300;
  for (const auto& p : points) {
    const Eigen::Vector3d x = p - head;
    smin = std::min(smin, x.dot(S));
    smax = std::max(smax, x.dot(S));
    tmin = std::min(tmin, x.dot(T));
    tmax = std::max(tmax, x.dot(T));
  }
  const double length = hi - lo;
  const double span = std::max({smax - smin, tmax - tmin, 1e-3 * length});
  // A margin of 10% of the cross-section on every side (and never a flat box).
  const double m = 0.1 * span;
  smin -= m; smax += m; tmin -= m; tmax += m;
  smax = std::max(smax, smin + 0.2 * span);
  tmax = std::max(tmax, tmin + 0.2 * span);
  // Spacing of the skin: the points cover about the box's side surface.
  const double area = 2.0 * ((smax - smin) + (tmax - tmin)) * length;
  const double spacing = std::sqrt(area / static_cast<double>(points.size()));
  const int along = std::clamp(static_cast<int>(std::lround(length / spacing)), min_along, 16);
  const int across = std::clamp(static_cast<int>(std::lround(std::max(smax - smin, tmax - tmin) / spacing)), 2, 4);
  box.origin = head + smin * S + tmin * T + lo * d;
  box.axes.col(0) = (smax - smin) * S;
  box.axes.col(1) = (tmax - tmin) * T;
  box.axes.col(2) = length * d;
  box.divisions = {across, across, along};
  box.degree = {2, 2, 3};
  return true;
}

// A joint's cage reaches this far down each child's bone (fraction of its length).
constexpr double kCageChildFraction = 0.3;

// A closed box cage of `n` × `n` × `n` quads a side, in the frame (centre, axes) over [lo, hi],
// its faces counter-clockwise seen from outside.
core::Cage GridBoxCage(const Eigen::Vector3d& centre, const Eigen::Matrix3d& axes, const Eigen::Vector3d& lo,
                       const Eigen::Vector3d& hi, int n) {
  core::Cage cage;
  std::map<std::array<int, 3>, std::int32_t> index;
  std::vector<Eigen::Vector3d> points;
  auto vertex = [&](std::array<int, 3> g) {
    auto [it, added] = index.emplace(g, static_cast<std::int32_t>(points.size()));
    if (added) {
      Eigen::Vector3d local;
      for (int a = 0; a < 3; ++a) local[a] = lo[a] + (hi[a] - lo[a]) * g[static_cast<std::size_t>(a)] / n;
      points.push_back(centre + axes * local);
    }
    return it->second;
  };
  std::vector<std::array<std::int32_t, 4>> faces;
  for (int a = 0; a < 3; ++a)
    for (int side = 0; side <= n; side += n) {
      const int b = (a + 1) % 3, c = (a + 2) % 3;
      for (int i = 0; i < n; ++i)
        for (int k = 0; k < n; ++k) {
          std::array<std::array<int, 3>, 4> g{};
          const int corner[4][2] = {{i, k}, {i + 1, k}, {i + 1, k + 1}, {i, k + 1}};
          for (int q = 0; q < 4; ++q) {
            g[static_cast<std::size_t>(q)][static_cast<std::size_t>(a)] = side;
            g[static_cast<std::size_t>(q)][static_cast<std::size_t>(b)] = corner[q][0];
            g[static_cast<std::size_t>(q)][static_cast<std::size_t>(c)] = corner[q][1];
          }
          // (b, c, a) is a cyclic frame: the quad turns about +a, outward on the hi side.
          if (side == 0) std::swap(g[1], g[3]);
          faces.push_back({vertex(g[0]), vertex(g[1]), vertex(g[2]), vertex(g[3])});
        }
    }
  // A left-handed frame turns every face inside out.
  const bool flip = axes.determinant() < 0;
  cage.mesh.positions.resize(static_cast<Eigen::Index>(points.size()), 3);
  for (std::size_t v = 0; v < points.size(); ++v) cage.mesh.positions.row(static_cast<Eigen::Index>(v)) = points[v].cast<float>().transpose();
  for (auto f : faces) {
    if (flip) std::swap(f[1], f[3]);
    cage.mesh.AddFace(f);
  }
  return cage;
}

}  // namespace

RigDefinition InitRig(const Scene& scene, const RigInitOptions& options, std::vector<std::string>* report,
                      core::TaskRunner& runner) {
  RigDefinition def;
  def.source = "exo rig init";
  const Skeleton& sk = scene.skeleton;
  const std::size_t J = static_cast<std::size_t>(sk.joint_count());
  const InitSkin skin = GatherInitSkin(scene);
  ScenePose pose;
  pose.Resize(scene);
  EvaluatePose(scene, nullptr, 0.0f, pose);
  std::vector<Eigen::Vector3d> at(J);
  for (std::size_t j = 0; j < J; ++j) at[j] = pose.world_from_joint[j].topRightCorner<3, 1>().cast<double>();
  std::vector<std::vector<std::int32_t>> children(J);
  for (std::size_t j = 0; j < J; ++j)
    if (sk.parents[j] >= 0) children[static_cast<std::size_t>(sk.parents[j])].push_back(static_cast<std::int32_t>(j));
  // The vertices each joint owns (weight > ½).
  std::vector<std::vector<std::uint32_t>> owned(J);
  for (std::uint32_t v = 0; v < skin.positions.size(); ++v)
    for (const auto& [j, w] : skin.weights[v])
      if (w > 0.5f) owned[static_cast<std::size_t>(j)].push_back(v);
  auto skinned = [&](std::int32_t j) { return j >= 0 && owned[static_cast<std::size_t>(j)].size() >= options.min_vertices; };
  // Every node has a reference a rig file can use (its unique name, else nodes[N]).
  const NodeNames nodes(scene);
  auto ref = [&](std::int32_t j) -> const std::string& { return nodes.Reference(j); };
  std::set<std::int32_t> wanted;
  for (const std::string& name : options.joints) {
    std::string why;
    const std::int32_t j = nodes.Find(name, &why);
    if (j < 0) throw core::InputError("--joints: " + why);
    wanted.insert(j);
  }
  auto selected = [&](std::int32_t j) { return wanted.empty() || wanted.count(j); };
  auto say = [&](const std::string& s) {
    if (report) report->push_back(s);
  };
  // The one skinned child of a joint (−1: none or several).
  auto skinned_child = [&](std::int32_t j) {
    std::int32_t c = -1;
    for (std::int32_t k : children[static_cast<std::size_t>(j)])
      if (skinned(k)) {
        if (c >= 0) return -2;
        c = k;
      }
    return c;
  };
  // Radius of a bone: the median distance of its owned vertices to the bone's line.
  auto radius = [&](std::int32_t j, const Eigen::Vector3d& d) {
    std::vector<double> r;
    for (std::uint32_t v : owned[static_cast<std::size_t>(j)]) {
      const Eigen::Vector3d x = skin.positions[v].cast<double>() - at[static_cast<std::size_t>(j)];
      r.push_back((x - x.dot(d) * d).norm());
    }
    if (r.empty()) return 0.0;
    std::nth_element(r.begin(), r.begin() + static_cast<std::ptrdiff_t>(r.size() / 2), r.end());
    return r[r.size() / 2];
  };
  auto bone_length = [&](std::int32_t j, std::int32_t c) { return (at[static_cast<std::size_t>(c)] - at[static_cast<std::size_t>(j)]).norm(); };

  // Chains: runs of bones each joint of which has one child, of at least 3 short bones (length
  // below the bone's diameter: 4 joints) or of at least 5 bones of any length (6 joints: a tail;
  // limbs have 3 bones between branches).
  std::vector<bool> in_chain(J, false);
  std::vector<LayerDef> layers;
  for (std::size_t j0 = 0; j0 < J; ++j0) {
    const std::int32_t p = sk.parents[j0];
    auto short_bone = [&](std::int32_t j) {
      if (children[static_cast<std::size_t>(j)].size() != 1 || !skinned(j)) return false;
      const std::int32_t c = children[static_cast<std::size_t>(j)][0];
      const double L = bone_length(j, c);
      if (!(L > 0)) return false;
      const Eigen::Vector3d d = (at[static_cast<std::size_t>(c)] - at[j]) / L;
      return L < 2.0 * radius(j, d);
    };
    auto chain_bone = [&](std::int32_t j) {
      return children[static_cast<std::size_t>(j)].size() == 1 && skinned(j) &&
             bone_length(j, children[static_cast<std::size_t>(j)][0]) > 0;
    };
    const std::int32_t j = static_cast<std::int32_t>(j0);
    if (!selected(j) || in_chain[j0]) continue;
    std::vector<std::int32_t> chain;
    if (short_bone(j) && !(p >= 0 && short_bone(p))) {  // short chains start at their first short bone
      chain = {j};
      while (short_bone(chain.back())) chain.push_back(children[static_cast<std::size_t>(chain.back())][0]);
    }
    if (chain.size() < 4 && chain_bone(j) && !(p >= 0 && chain_bone(p))) {  // long ones at their first bone
      chain = {j};
      while (chain_bone(chain.back())) chain.push_back(children[static_cast<std::size_t>(chain.back())][0]);
      if (chain.size() < 6) chain.clear();
    }
    if (chain.size() < 4) continue;
    LayerDef l;
    l.kind = LayerDefKind::kPolyline;
    l.name = ref(j) + "_chain";
    for (std::int32_t k : chain) {
      l.chain.push_back(ref(k));
      in_chain[static_cast<std::size_t>(k)] = true;
    }
    layers.push_back(std::move(l));
  }
  for (std::size_t j0 = 0; j0 < J; ++j0) {
    const std::int32_t j = static_cast<std::int32_t>(j0);
    if (in_chain[j0] || !selected(j) || !skinned(j)) continue;
    const std::int32_t p = sk.parents[j0];
    std::int32_t c = skinned_child(j);
    if (c == -1 && children[j0].size() == 1) c = children[j0][0];
    if (c == -2) continue;
    const Eigen::Vector3d J0 = at[j0];
    Eigen::Vector3d C;
    if (c >= 0) {
      C = at[static_cast<std::size_t>(c)];
    } else if (children[j0].empty() && p >= 0 && (J0 - at[static_cast<std::size_t>(p)]).norm() > 0) {
      // A leaf: its bone goes on along the parent's direction as far as the skin it owns.
      const Eigen::Vector3d dp = (J0 - at[static_cast<std::size_t>(p)]).normalized();
      double reach = 0.0;
      for (std::uint32_t v : owned[j0]) reach = std::max(reach, (skin.positions[v].cast<double>() - J0).dot(dp));
      if (!(reach > 0)) continue;
      C = J0 + reach * dp;
    } else {
      continue;
    }
    const double Lc = (C - J0).norm();
    if (!(Lc > 0)) continue;
    const Eigen::Vector3d dc = (C - J0) / Lc;
    const std::string end = children[j0].size() > 1 && c >= 0 ? ref(c) : std::string();
    // The joint lattice: between a skinned parent bone and this bone.
    if (skinned(p)) {
      const double Lp = (J0 - at[static_cast<std::size_t>(p)]).norm();
      if (Lp > 0) {
        const Eigen::Vector3d dp = (J0 - at[static_cast<std::size_t>(p)]) / Lp;
        Eigen::Vector3d d = dp + dc;
        d = d.norm() > 1e-6 ? Eigen::Vector3d(d.normalized()) : dc;
        const double h = 0.5 * std::min(Lp, Lc);
        std::vector<Eigen::Vector3d> pts;
        for (std::uint32_t v = 0; v < skin.positions.size(); ++v) {
          const Eigen::Vector3d x = skin.positions[v].cast<double>();
          if (std::abs((x - J0).dot(d)) <= h && WeightOn(skin.weights[v], j, p) > 0.5f) pts.push_back(x);
        }
        LayerDef l;
        l.kind = LayerDefKind::kJointLattice;
        l.name = ref(j) + "_joint";
        l.joint = ref(j);
        l.end_joint = end;
        // At least 12 divisions along a joint: its planes turn by fractions of the joint's twist,
        // and the skin between two planes turned apart shrinks towards the chord (a half turn over
        // 6 divisions keeps 0.89 of the radius, over 12, 0.97).
        if (FitBox(pts, J0, d, dc - dp, -h, h, options.min_vertices, 12, l.lattice)) layers.push_back(std::move(l));
      }
    }
    // The bone lattice: the middle of a long bone.
    if (Lc > 3.0 * radius(j, dc)) {
      std::vector<Eigen::Vector3d> pts;
      for (std::uint32_t v : owned[j0]) {
        const Eigen::Vector3d x = skin.positions[v].cast<double>();
        const double u = (x - J0).dot(dc);
        if (u >= 0.2 * Lc && u <= 0.8 * Lc) pts.push_back(x);
      }
      LayerDef l;
      l.kind = LayerDefKind::kBoneLattice;
      l.name = ref(j) + "_bone";
      l.joint = ref(j);
      l.end_joint = end;
      if (FitBox(pts, J0, dc, Eigen::Vector3d::Zero(), 0.2 * Lc, 0.8 * Lc, options.min_vertices, 3, l.lattice)) layers.push_back(std::move(l));
    }
  }
  // Cages at the joints with several skinned children (hips into the legs, the chest into the
  // shoulders and the neck): a box around the skin the joint and the first part of each child's
  // bone dominate, with a margin, its vertices riding the bones of the skin around them.
  std::vector<std::size_t> subtree_owned(J, 0);  // vertices owned by a joint and its descendants
  for (std::size_t j0 = J; j0-- > 0;) {
    subtree_owned[j0] += owned[j0].size();
    if (sk.parents[j0] >= 0) subtree_owned[static_cast<std::size_t>(sk.parents[j0])] += subtree_owned[j0];
  }
  if (options.cages)
    for (std::size_t j0 = 0; j0 < J; ++j0) {
      const std::int32_t j = static_cast<std::int32_t>(j0);
      if (in_chain[j0] || !selected(j)) continue;
      // Several children carry skin below them (Fox's legs own nothing themselves: their skin
      // starts further down, or the hip owns it).
      std::size_t branches = 0;
      for (std::int32_t k : children[j0]) branches += subtree_owned[static_cast<std::size_t>(k)] >= options.min_vertices;
      if (branches < 2) continue;
      std::vector<std::int32_t> kids;
      for (std::int32_t k : children[j0])
        if (skinned(k)) kids.push_back(k);
      // Each child's bone: its direction and length (to its only child, its children's mean, or a
      // leaf's reach along the bone from the joint).
      std::map<std::int32_t, std::pair<Eigen::Vector3d, double>> bone;
      for (std::int32_t k : kids) {
        const Eigen::Vector3d head = at[static_cast<std::size_t>(k)];
        const auto& gk = children[static_cast<std::size_t>(k)];
        Eigen::Vector3d tail = Eigen::Vector3d::Zero();
        for (std::int32_t g : gk) tail += at[static_cast<std::size_t>(g)] / static_cast<double>(gk.size());
        Eigen::Vector3d d = gk.empty() ? Eigen::Vector3d(head - at[j0]) : Eigen::Vector3d(tail - head);
        if (!(d.norm() > 0)) continue;
        d.normalize();
        double L = gk.empty() ? 0.0 : (tail - head).norm();
        if (gk.empty())
          for (std::uint32_t v : owned[static_cast<std::size_t>(k)]) L = std::max(L, (skin.positions[v].cast<double>() - head).dot(d));
        if (L > 0) bone[k] = {d, L};
      }
      std::vector<std::uint32_t> region, own;  // the box's skin; the part the joint dominates
      for (std::uint32_t v = 0; v < skin.positions.size(); ++v) {
        std::int32_t best = -1;
        float bw = 0.0f;
        for (const auto& [b, w] : skin.weights[v])
          if (w > bw) best = b, bw = w;
        if (best == j) {
          region.push_back(v);
          own.push_back(v);
        } else if (auto it = bone.find(best); it != bone.end()) {
          const double u = (skin.positions[v].cast<double>() - at[static_cast<std::size_t>(best)]).dot(it->second.first);
          if (u <= kCageChildFraction * it->second.second) region.push_back(v);
        }
      }
      if (region.size() < options.min_vertices) continue;
      // The box: principal axes of the region, its extents with a margin on every side.
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (std::uint32_t v : region) mean += skin.positions[v].cast<double>();
      mean /= static_cast<double>(region.size());
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (std::uint32_t v : region) {
        const Eigen::Vector3d x = skin.positions[v].cast<double>() - mean;
        cov += x * x.transpose();
      }
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
      Eigen::Matrix3d axes = eig.eigenvectors();
      axes.col(2) = axes.col(0).cross(axes.col(1));
      Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = Eigen::Vector3d::Constant(-1e300);
      for (std::uint32_t v : region) {
        const Eigen::Vector3d x = axes.transpose() * (skin.positions[v].cast<double>() - mean);
        lo = lo.cwiseMin(x);
        hi = hi.cwiseMax(x);
      }
      const double largest = (hi - lo).maxCoeff();
      if (!(largest > 0)) continue;
      const Eigen::Vector3d pad = 0.1 * (hi - lo) + Eigen::Vector3d::Constant(0.05 * largest);
      lo -= pad;
      hi += pad;
      LayerDef l;
      l.kind = LayerDefKind::kCage;
      l.name = ref(j) + "_cage";
      // It reaches the skin the joint carries (the children's skin stays with their lattices):
      // without this the chest's cage pulled the shoulders in and the hips' lost volume.
      l.joint = ref(j);
      l.cage = GridBoxCage(mean, axes, lo, hi, 2);
      l.cage_level = 1;
      // No chain correction: pulling a vertex that rides several bones back to its rest distance
      // from each of them pinched the hips (exo quality, docs/rig.md).
      l.correction = 0.0;
      // Each cage vertex rides the bones of the skin the cage moves around it: the skin weights of
      // its 8 nearest vertices the joint dominates (inverse distance), the 4 largest kept,
      // renormalised. (Riding the children's skin too, the torso's end of the tube figure followed
      // its legs.)
      if (own.empty()) continue;
      for (Eigen::Index c = 0; c < l.cage.mesh.positions.rows(); ++c) {
        const Eigen::Vector3d p = l.cage.mesh.positions.row(c).transpose().cast<double>();
        std::vector<std::pair<double, std::uint32_t>> near;
        for (std::uint32_t v : own) near.push_back({(skin.positions[v].cast<double>() - p).squaredNorm(), v});
        const std::size_t n = std::min<std::size_t>(8, near.size());
        std::partial_sort(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(n), near.end());
        std::map<std::int32_t, double> w;
        for (std::size_t i = 0; i < n; ++i)
          for (const auto& [b, x] : skin.weights[near[i].second]) w[b] += x / (std::sqrt(near[i].first) + 1e-9);
        std::vector<std::pair<double, std::int32_t>> sorted;
        for (const auto& [b, x] : w) sorted.push_back({x, b});
        std::sort(sorted.rbegin(), sorted.rend());
        sorted.resize(std::min<std::size_t>(sorted.size(), 4));
        double sum = 0.0;
        for (const auto& e : sorted) sum += e.first;
        std::vector<std::pair<std::string, double>> list;
        for (const auto& [x, b] : sorted) list.push_back({ref(b), x / sum});
        l.attachments.push_back(std::move(list));
      }
      layers.push_back(std::move(l));
    }
  // Keep the layers the builder accepts.
  for (LayerDef& l : layers) {
    RigDefinition one;
    one.source = "exo rig init";
    one.layers.push_back(l);
    try {
      RigBuildSummary summary;
      (void)BuildRig(scene, one, {}, runner, &summary);
      std::ostringstream s;
      s << l.name << ": " << ToString(l.kind);
      if (l.kind == LayerDefKind::kPolyline) s << " of " << l.chain.size() << " joints";
      else if (l.kind == LayerDefKind::kCage)
        s << " of " << l.cage.mesh.vertex_count() << " vertices, " << l.cage.mesh.face_count() << " faces, level " << l.cage_level;
      else s << " " << l.lattice.divisions[0] + 1 << "×" << l.lattice.divisions[1] + 1 << "×" << l.lattice.divisions[2] + 1;
      s << ", " << summary.layers[0].vertices << " vertices";
      say(s.str());
      def.layers.push_back(std::move(l));
    } catch (const core::InputError& e) {
      say(l.name + ": left out (" + e.what() + ")");
    }
  }
  return def;
}

}  // namespace exo::rig
