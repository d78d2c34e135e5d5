#include "app/fit_job.h"

#include <algorithm>
#include <chrono>

#include "exo/core/offline/error.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/offline/rig_file.h"

namespace exo::viewer {

namespace {

/// The rig's skin at `locals` (dt = 0: the driven shape, as the viewer shows it).
std::vector<Eigen::Vector3d> SkinAt(const rig::Rig& rig, std::span<const rig::Transform> locals, core::TaskRunner& runner) {
  rig::RigInstance instance;
  instance.Resize(rig, false);
  instance.SetRest(rig);
  std::copy(locals.begin(), locals.begin() + static_cast<std::ptrdiff_t>(std::min(locals.size(), instance.locals.size())),
            instance.locals.begin());
  if (!rig::EvaluateRig(rig, instance, 0.0, runner)) throw core::InputError("the pose does not fit the rig's skeleton");
  const std::span<const core::Vec3f> p = instance.positions();
  std::vector<Eigen::Vector3d> out(p.size());
  for (std::size_t v = 0; v < p.size(); ++v) out[v] = p[v].cast<double>();
  return out;
}

std::vector<float> VertexErrors(std::span<const Eigen::Vector3d> x, std::span<const Eigen::Vector3d> target, double diagonal) {
  std::vector<float> e(x.size());
  for (std::size_t v = 0; v < x.size(); ++v) e[v] = static_cast<float>((x[v] - target[v]).norm() / diagonal);
  return e;
}

struct Cancelled {};

}  // namespace

FitJob::FitJob(const rig::Scene& scene, std::filesystem::path model_path, const rig::RigDefinition& definition,
               const rig::Rig& rig, rig::FitTargets targets)
    : scene_(scene), model_path_(std::move(model_path)), definition_(definition), rig_(rig), targets_(std::move(targets)) {
  outcome_.from_text = rig::RigDefinitionToJson(definition_);
  progress_.examples = static_cast<int>(targets_.examples.size());
  progress_.stage = "starting";
  thread_ = std::thread([this] { Run(); });
}

FitJob::~FitJob() {
  Cancel();
  Wait();
}

void FitJob::Wait() {
  if (thread_.joinable()) thread_.join();
}

FitProgress FitJob::progress() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return progress_;
}

void FitJob::SetProgress(const FitProgress& p) {
  std::lock_guard<std::mutex> lock(mutex_);
  progress_ = p;
}

void FitJob::Run() {
  const auto t0 = std::chrono::steady_clock::now();
  // One thread: the viewer's own pool stays with the frame (playback, the document's edits).
  core::SerialRunner runner;
  const std::size_t E = targets_.examples.size();
  // Stages: the bind without correctives (when there are some), E fits, the bind of the result.
  const float stages = static_cast<float>(E + 1);
  try {
    rig::FitOptions options = targets_.options;
    options.threads = 1;
    rig::RigDefinition base = definition_;
    base.correctives.clear();
    if (!definition_.correctives.empty()) {
      SetProgress({0.0f, 0, static_cast<int>(E), 0, 0.0, "binding the rig without its correctives"});
      rig_ = rig::BuildRig(scene_, base, rig::RigBuildOptions{}, runner);
    }
    const core::Bounds3f b = core::ComputeBounds(rig_.rest_positions);
    outcome_.diagonal = std::max(static_cast<double>((b.max - b.min).norm()), 1e-12);
    std::vector<std::vector<Eigen::Vector3d>> offsets, targets;
    std::vector<std::vector<rig::Transform>> poses;
    for (std::size_t i = 0; i < E; ++i) {
      if (cancel_) throw Cancelled{};
      const rig::FitExample& e = targets_.examples[i];
      FitProgress p{static_cast<float>(i) / stages, static_cast<int>(i), static_cast<int>(E), 0, 0.0, "fitting " + e.name};
      SetProgress(p);
      const rig::ResolvedFitExample resolved =
          rig::ResolveFitExample(scene_, model_path_, targets_, i, rig_.skinning, rig_.vertex_count, runner);
      options.on_iteration = [&](const rig::FitIteration& it) {
        p.iteration = it.iteration;
        p.cost = it.cost;
        // Within an example, the first iterations do most of the work: 1 − 1/(n + 1).
        p.fraction = (static_cast<float>(i) + 1.0f - 1.0f / static_cast<float>(it.iteration + 2)) / stages;
        SetProgress(p);
        return !cancel_;
      };
      const rig::FitResult fit = rig::FitCorrectives(rig_, resolved.locals, resolved.target, options, runner,
                                                     e.where + ".target (" + e.target.string() + ")");
      if (fit.summary.cancelled || cancel_) throw Cancelled{};
      FitExampleOutcome o;
      o.name = e.name;
      o.locals = resolved.locals;
      const std::vector<Eigen::Vector3d> before = SkinAt(rig_, resolved.locals, runner);
      o.error_before = VertexErrors(before, resolved.target, outcome_.diagonal);
      o.before = rig::MeasureFitError(before, resolved.target);
      o.solved = fit.after;
      o.iterations = fit.summary.iterations;
      o.termination = fit.summary.termination;
      o.converged = fit.summary.converged;
      outcome_.examples.push_back(std::move(o));
      offsets.push_back(fit.offsets);
      poses.push_back(resolved.locals);
      targets.push_back(resolved.target);
    }
    if (cancel_) throw Cancelled{};
    SetProgress({static_cast<float>(E) / stages, static_cast<int>(E), static_cast<int>(E), 0, 0.0, "binding the fitted rig"});
    outcome_.fitted = definition_;
    outcome_.fitted.correctives = rig::MakeCorrectiveSets(rig_, scene_, base, targets_, offsets, poses);
    // The error after, as the viewer will show it: the fitted rig bound, its RBFs at each pose.
    rig::RigBuildOptions build;
    build.previous = &rig_;
    build.previous_definition = &base;
    const rig::Rig fitted = rig::BuildRig(scene_, outcome_.fitted, build, runner);
    for (std::size_t i = 0; i < E; ++i) {
      const std::vector<Eigen::Vector3d> after = SkinAt(fitted, poses[i], runner);
      outcome_.examples[i].error_after = VertexErrors(after, targets[i], outcome_.diagonal);
      outcome_.examples[i].after = rig::MeasureFitError(after, targets[i]);
    }
  } catch (const Cancelled&) {
    outcome_.cancelled = true;
    outcome_.examples.clear();
    outcome_.fitted = {};
  } catch (const std::exception& e) {
    outcome_.error = e.what();
    outcome_.examples.clear();
  }
  outcome_.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  SetProgress({1.0f, static_cast<int>(E), static_cast<int>(E), 0, 0.0,
               outcome_.cancelled ? "cancelled" : outcome_.error.empty() ? "done" : "failed"});
  done_ = true;
}

}  // namespace exo::viewer
