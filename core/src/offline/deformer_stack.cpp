#include <chrono>
#include <cmath>

#include "exo/core/frame.h"
#include "exo/core/offline/deformer.h"
#include "exo/core/offline/error.h"

namespace exo::core {

void Deformer::TransformNormals(std::span<const Vec3f>, std::span<Vec3f>, TaskRunner&) const {}

LocalFrame ReadFrame(const SpecNode& entry) {
  LocalFrame frame;
  auto f = entry.Find("frame");
  if (!f) return frame;
  f->ExpectObject();
  if (f->Has("origin")) frame.origin = (*f)["origin"].Vec3().cast<float>();
  const char* names[3] = {"x", "y", "z"};
  Eigen::Matrix3d axes;
  for (int i = 0; i < 3; ++i) axes.col(i) = (*f)[names[i]].Vec3();
  f->Finish();
  const double err = (axes.transpose() * axes - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (!(err <= 1e-4))
    f->Fail("axes x, y, z must be orthonormal (|AᵀA − I| = " + std::to_string(err) + ")");
  frame.axes = axes.cast<float>();
  return frame;
}

DeformStack ParseDeformStack(const SpecNode& root) {
  root.ExpectObject();
  DeformStack stack;
  stack.spec_file = root.file();
  const std::string normals = root.Choice("normals", {"auto", "transform", "recompute", "none"}, "auto");
  stack.normals = normals == "transform" ? NormalsMode::kTransform
                  : normals == "recompute" ? NormalsMode::kRecompute
                  : normals == "none"      ? NormalsMode::kNone
                                           : NormalsMode::kAuto;
  const SpecNode list = root["deformers"];
  for (std::size_t i = 0; i < list.ArraySize(); ++i) stack.deformers.push_back(MakeDeformer(list.At(i)));
  root.Finish();
  return stack;
}

DeformStack LoadDeformStack(const std::filesystem::path& spec_file) {
  return ParseDeformStack(ReadSpecFile(spec_file));
}

std::unique_ptr<Deformer> MakeDeformerOfType(const std::string& type, const SpecNode& entry);

std::unique_ptr<Deformer> MakeDeformer(const SpecNode& entry) {
  entry.ExpectObject();
  const std::string type = entry["type"].String();
  auto d = MakeDeformerOfType(type, entry);
  if (!d) {
    std::string list;
    for (auto t : DeformerTypes()) list += (list.empty() ? "" : ", ") + std::string(t);
    entry["type"].Fail("unknown deformer type \"" + type + "\" (known: " + list + ")");
  }
  entry.Finish();
  return d;
}

Mesh DeformStack::Run(const Mesh& rest, TaskRunner& runner, nlohmann::json* report, std::size_t bind_from) {
  using Clock = std::chrono::steady_clock;
  auto seconds = [](Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double>(b - a).count();
  };
  const bool had_normals = rest.has_normals();
  bool transform = normals == NormalsMode::kTransform || (normals == NormalsMode::kAuto && had_normals);
  Mesh current = rest;
  if (transform && !had_normals) RecomputeNormals(current);
  Points3f next_positions(current.positions.rows(), 3);
  Points3f next_normals;
  bool recompute = normals == NormalsMode::kRecompute;
  if (report) (*report)["deformers"] = nlohmann::json::array();
  for (std::size_t i = 0; i < deformers.size(); ++i) {
    Deformer& d = *deformers[i];
    const auto t0 = Clock::now();
    if (i >= bind_from) d.Bind(current, runner);
    const auto t1 = Clock::now();
    d.Apply(AsSpan(current.positions), AsSpan(next_positions), runner);
    const auto t2 = Clock::now();
    if (transform) {
      if (d.HasJacobian()) {
        next_normals = current.normals;
        d.TransformNormals(AsSpan(current.positions), AsSpan(next_normals), runner);
        current.normals.swap(next_normals);
      } else {
        recompute = true;
      }
    }
    const auto t3 = Clock::now();
    if (report) {
      nlohmann::json r = {{"type", d.type()},
                          {"bind_seconds", seconds(t0, t1)},
                          {"apply_seconds", seconds(t1, t2)},
                          {"normals_seconds", seconds(t2, t3)}};
      d.Report(r, current, AsSpan(next_positions));
      (*report)["deformers"].push_back(r);
    }
    current.positions.swap(next_positions);
  }
  if (normals == NormalsMode::kNone) {
    current.normals.resize(0, 3);
  } else if (recompute) {
    RecomputeNormals(current);
  }
  if (report) {
    (*report)["vertices"] = current.vertex_count();
    (*report)["faces"] = current.face_count();
    (*report)["threads"] = runner.thread_count();
    (*report)["normals"] = normals == NormalsMode::kNone ? "none"
                           : recompute                   ? "recomputed"
                           : transform                   ? "transformed"
                                                         : "none";
  }
  return current;
}

}  // namespace exo::core
