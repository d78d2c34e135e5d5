#include "exo/core/offline/obj.h"

#include <array>
#include <charconv>
#include <cmath>
#include <ostream>
#include <vector>

#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/error.h"

namespace exo::core {
namespace {

struct Cursor {
  const char* p;
  const char* end;
  void SkipSpace() {
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\r')) ++p;
  }
  bool AtEnd() {
    SkipSpace();
    return p >= end || *p == '#';
  }
  std::string_view Word() {
    SkipSpace();
    const char* b = p;
    while (p < end && *p != ' ' && *p != '\t' && *p != '\r') ++p;
    return {b, static_cast<std::size_t>(p - b)};
  }
};

class ObjParser {
 public:
  ObjParser(std::string_view text, const std::string& name) : text_(text), name_(name) {}

  ObjMesh Parse() {
    std::size_t pos = 0;
    while (pos <= text_.size()) {
      ++line_;
      std::size_t nl = text_.find('\n', pos);
      if (nl == std::string_view::npos) nl = text_.size();
      ParseLine(text_.substr(pos, nl - pos));
      pos = nl + 1;
    }
    Finish();
    return std::move(mesh_);
  }

 private:
  [[noreturn]] void Fail(const std::string& what) const {
    throw InputError(name_ + ":" + std::to_string(line_) + ": " + what);
  }

  float Number(Cursor& c, const char* what) {
    const std::string_view w = c.Word();
    if (w.empty()) Fail(std::string("expected ") + what);
    float v = 0;
    auto [ptr, ec] = std::from_chars(w.data(), w.data() + w.size(), v);
    if (ec == std::errc::result_out_of_range) Fail("number '" + std::string(w) + "' out of range");
    if (ec != std::errc() || ptr != w.data() + w.size())
      Fail("expected " + std::string(what) + ", got '" + std::string(w) + "'");
    if (!std::isfinite(v)) Fail("number '" + std::string(w) + "' is not finite");
    return v;
  }

  // Resolves a 1-based or negative OBJ index against `count` items; returns the 0-based index.
  std::int32_t Index(std::string_view s, std::size_t count, const char* what) {
    long long v = 0;
    auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec != std::errc() || ptr != s.data() + s.size())
      Fail(std::string("bad ") + what + " index '" + std::string(s) + "'");
    const long long n = static_cast<long long>(count);
    const long long resolved = v < 0 ? n + v : v - 1;
    if (v == 0 || resolved < 0 || resolved >= n)
      Fail(std::string(what) + " index " + std::string(s) + " out of range (" + std::to_string(count) +
           (std::string(what) == "face" ? " vertices)" : std::string(" ") + what + "s)"));
    return static_cast<std::int32_t>(resolved);
  }

  void ParseLine(std::string_view line) {
    Cursor c{line.data(), line.data() + line.size()};
    if (c.AtEnd()) return;
    const std::string_view key = c.Word();
    if (key == "v") {
      for (int i = 0; i < 3; ++i) positions_.push_back(Number(c, "a coordinate"));
    } else if (key == "vn") {
      for (int i = 0; i < 3; ++i) vn_.push_back(Number(c, "a normal coordinate"));
      ExpectEnd(c);
    } else if (key == "vt") {
      std::array<float, 3> t{0, 0, 0};
      int n = 0;
      while (!c.AtEnd()) {
        if (n == 3) Fail("vt has more than 3 values");
        t[static_cast<std::size_t>(n++)] = Number(c, "a texture coordinate");
      }
      if (n == 0) Fail("vt needs at least 1 value");
      vt_dims_ = std::max(vt_dims_, n);
      vt_.push_back(t);
    } else if (key == "f") {
      ParseFace(c);
    } else if (key == "o" || key == "g" || key == "usemtl" || key == "s") {
      c.SkipSpace();
      std::string value(c.p, c.end);
      while (!value.empty() && (value.back() == '\r' || value.back() == ' ')) value.pop_back();
      mesh_.groups.push_back({key == "o" ? 'o' : key == "g" ? 'g' : key == "s" ? 's' : 'u', value,
                              mesh_.face_count()});
    } else if (key == "mtllib") {
      c.SkipSpace();
      mesh_.groups.push_back({'m', std::string(c.p, c.end), mesh_.face_count()});
    }
    // Other statements (l, p, curves, vp, ...) are not polygons and are skipped.
  }

  void ExpectEnd(Cursor& c) {
    if (!c.AtEnd()) Fail("unexpected '" + std::string(c.Word()) + "'");
  }

  void ParseFace(Cursor& c) {
    const std::size_t nverts = positions_.size() / 3;
    const std::size_t first = mesh_.face_vertices.size();
    int corners = 0;
    while (!c.AtEnd()) {
      const std::string_view w = c.Word();
      const std::size_t s1 = w.find('/');
      const std::string_view vs = w.substr(0, s1);
      const std::int32_t v = Index(vs, nverts, "face");
      std::int32_t t = -1, n = -1;
      if (s1 != std::string_view::npos) {
        const std::string_view rest = w.substr(s1 + 1);
        const std::size_t s2 = rest.find('/');
        const std::string_view ts = rest.substr(0, s2);
        if (!ts.empty()) t = Index(ts, vt_.size(), "texture coordinate");
        if (s2 != std::string_view::npos) {
          const std::string_view ns = rest.substr(s2 + 1);
          if (ns.empty() || ns.find('/') != std::string_view::npos) Fail("bad face corner '" + std::string(w) + "'");
          n = Index(ns, vn_.size() / 3, "normal");
        }
      }
      // Attribute arrays start at the first corner that has the attribute, padded with -1.
      if (t >= 0 && !has_texcoords_) {
        mesh_.face_texcoords.assign(first + static_cast<std::size_t>(corners), -1);
        has_texcoords_ = true;
      }
      if (has_texcoords_) mesh_.face_texcoords.push_back(t);
      if (n >= 0 && !has_normals_) {
        corner_normal_.assign(first + static_cast<std::size_t>(corners), -1);
        has_normals_ = true;
      }
      if (has_normals_) corner_normal_.push_back(n);
      mesh_.face_vertices.push_back(v);
      ++corners;
    }
    if (corners < 3) Fail("face has " + std::to_string(corners) + " corners (at least 3 needed)");
    mesh_.face_offsets.push_back(static_cast<std::int32_t>(mesh_.face_vertices.size()));
  }

  void Finish() {
    const auto nv = static_cast<Eigen::Index>(positions_.size() / 3);
    mesh_.positions = Eigen::Map<const Points3f>(positions_.data(), nv, 3);
    if (has_texcoords_) mesh_.face_texcoords.resize(mesh_.face_vertices.size(), -1);
    if (!vt_.empty()) {
      mesh_.texcoords.resize(static_cast<Eigen::Index>(vt_.size()), vt_dims_);
      for (std::size_t i = 0; i < vt_.size(); ++i)
        for (int d = 0; d < vt_dims_; ++d)
          mesh_.texcoords(static_cast<Eigen::Index>(i), d) = vt_[i][static_cast<std::size_t>(d)];
    }
    if (has_normals_) {
      // A vertex whose corners all name one normal keeps it bit for bit; one whose corners name
      // several (split normals) gets their normalised average.
      corner_normal_.resize(mesh_.face_vertices.size(), -1);
      std::vector<std::int32_t> only(static_cast<std::size_t>(nv), -1);  // -1 none, -2 several
      Eigen::MatrixX3d sum = Eigen::MatrixX3d::Zero(nv, 3);
      for (std::size_t i = 0; i < corner_normal_.size(); ++i) {
        const std::int32_t n = corner_normal_[i];
        if (n < 0) continue;
        const std::int32_t v = mesh_.face_vertices[i];
        auto& o = only[static_cast<std::size_t>(v)];
        o = (o == -1 || o == n) ? n : -2;
        const auto k = 3 * static_cast<std::size_t>(n);
        sum.row(v) += Eigen::RowVector3d(vn_[k], vn_[k + 1], vn_[k + 2]);
      }
      mesh_.normals.resize(nv, 3);
      for (Eigen::Index v = 0; v < nv; ++v) {
        const std::int32_t o = only[static_cast<std::size_t>(v)];
        const double len = sum.row(v).norm();
        if (o >= 0)
          mesh_.normals.row(v) << vn_[3 * static_cast<std::size_t>(o)], vn_[3 * static_cast<std::size_t>(o) + 1],
              vn_[3 * static_cast<std::size_t>(o) + 2];
        else
          mesh_.normals.row(v) = len > 0 ? Eigen::RowVector3f((sum.row(v) / len).cast<float>())
                                         : Eigen::RowVector3f::Zero();
      }
    }
  }

  std::string_view text_;
  const std::string& name_;
  std::size_t line_ = 0;
  ObjMesh mesh_;
  std::vector<float> positions_, vn_;
  std::vector<std::array<float, 3>> vt_;
  int vt_dims_ = 0;
  std::vector<std::int32_t> corner_normal_;
  bool has_texcoords_ = false, has_normals_ = false;
};

void AppendFloat(std::string& s, float v) {
  char buf[32];
  auto [ptr, ec] = std::to_chars(buf, buf + sizeof buf, v);  // shortest round-trip form
  (void)ec;
  s.append(buf, ptr);
}

}  // namespace

ObjMesh ParseObj(std::string_view text, const std::string& name) { return ObjParser(text, name).Parse(); }

ObjMesh ReadObj(const std::filesystem::path& path) {
  const std::string text = ReadFile(path);
  return ParseObj(text, path.string());
}

void WriteObj(const ObjMesh& mesh, std::ostream& out) {
  std::string s;
  s.reserve(static_cast<std::size_t>(mesh.vertex_count()) * 40 + mesh.face_vertices.size() * 12);
  s += "# exoskin\n";
  for (const auto& g : mesh.groups)
    if (g.kind == 'm') s += "mtllib " + g.name + "\n";
  auto row3 = [&](const char* key, const Points3f& m, Eigen::Index r) {
    s += key;
    for (int d = 0; d < 3; ++d) {
      s += ' ';
      AppendFloat(s, m(r, d));
    }
    s += '\n';
  };
  for (Eigen::Index v = 0; v < mesh.positions.rows(); ++v) row3("v", mesh.positions, v);
  const bool normals = mesh.has_normals();
  if (normals)
    for (Eigen::Index v = 0; v < mesh.normals.rows(); ++v) row3("vn", mesh.normals, v);
  for (Eigen::Index t = 0; t < mesh.texcoords.rows(); ++t) {
    s += "vt";
    for (Eigen::Index d = 0; d < mesh.texcoords.cols(); ++d) {
      s += ' ';
      AppendFloat(s, mesh.texcoords(t, d));
    }
    s += '\n';
  }
  const bool tex = !mesh.face_texcoords.empty();
  std::size_t g = 0;
  char buf[16];
  auto index = [&](std::int32_t i) {
    auto [ptr, ec] = std::to_chars(buf, buf + sizeof buf, i + 1);
    (void)ec;
    s.append(buf, ptr);
  };
  for (std::int32_t f = 0; f <= mesh.face_count(); ++f) {
    for (; g < mesh.groups.size() && mesh.groups[g].first_face == f; ++g) {
      const auto& grp = mesh.groups[g];
      if (grp.kind == 'm') continue;
      s += grp.kind == 'o' ? "o" : grp.kind == 'g' ? "g" : grp.kind == 's' ? "s" : "usemtl";
      if (!grp.name.empty()) s += ' ' + grp.name;
      s += '\n';
    }
    if (f == mesh.face_count()) break;
    s += 'f';
    for (std::int32_t c = mesh.face_offsets[static_cast<std::size_t>(f)];
         c < mesh.face_offsets[static_cast<std::size_t>(f) + 1]; ++c) {
      const std::int32_t v = mesh.face_vertices[static_cast<std::size_t>(c)];
      s += ' ';
      index(v);
      const std::int32_t t = tex && static_cast<std::size_t>(c) < mesh.face_texcoords.size()
                                ? mesh.face_texcoords[static_cast<std::size_t>(c)] : -1;
      if (t >= 0 || normals) s += '/';
      if (t >= 0) index(t);
      if (normals) {
        s += '/';
        index(v);
      }
    }
    s += '\n';
    if (s.size() > (1u << 20)) {
      out.write(s.data(), static_cast<std::streamsize>(s.size()));
      s.clear();
    }
  }
  out.write(s.data(), static_cast<std::streamsize>(s.size()));
}

void WriteObj(const ObjMesh& mesh, const std::filesystem::path& path) {
  WriteFileAtomically(path, [&](std::ostream& out) { WriteObj(mesh, out); });
}

}  // namespace exo::core
