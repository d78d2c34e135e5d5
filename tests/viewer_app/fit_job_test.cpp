// The viewer's fit (viewer/app/fit_job.h) without a window: the bundled arm (assets/fit: one elbow
// lattice, four bends, targets sculpted by a creasing muscle) fitted on the job's thread against
// `exo fit`'s numbers (docs/fit.md: RMS 5.0e-4 … 2.7e-3 to 6e-7 … 3.5e-6), the per-vertex errors
// against the summary, the fitted rig's skin against the solve, progress and cancel through
// rig::FitOptions::on_iteration, and a target of the wrong size.
#include <gtest/gtest.h>

#include <algorithm>

#include "app/fit_job.h"
#include "exo/core/offline/error.h"
#include "exo/rig/offline/fit.h"
#include "exo/rig/offline/fit_targets.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/offline/rig_file.h"
#include "test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;

struct Arm {
  rig::LoadedCharacter character = rig::LoadGltf(GltfAsset("arm.glb"));
  rig::RigDefinition definition = rig::ReadRigFile(AssetsDir() / "fit" / "arm.rig.json");
  core::SerialRunner runner;
  rig::Rig rig = rig::BuildRig(character.scene, definition, {}, runner);
};

TEST(FitJob, TheArmsFitLowersEveryExamplesErrorAsExoFitDoes) {
  Arm arm;
  rig::FitTargets targets = rig::ReadFitTargets(AssetsDir() / "fit" / "targets.json");
  ASSERT_EQ(targets.examples.size(), 4u);
  viewer::FitJob job(arm.character.scene, GltfAsset("arm.glb"), arm.definition, arm.rig, targets);
  job.Wait();
  ASSERT_TRUE(job.done());
  const viewer::FitOutcome& o = job.outcome();
  ASSERT_TRUE(o.error.empty()) << o.error;
  ASSERT_FALSE(o.cancelled);
  ASSERT_EQ(o.examples.size(), 4u);
  EXPECT_EQ(job.progress().fraction, 1.0f);
  // One corrective set, for the elbow lattice, with the four examples and the rest.
  ASSERT_EQ(o.fitted.correctives.size(), 1u);
  EXPECT_EQ(o.fitted.correctives[0].features.size(), 5u);
  for (const viewer::FitExampleOutcome& e : o.examples) {
    SCOPED_TRACE(e.name);
    // docs/fit.md: from 5.0e-4 … 2.7e-3 to 6e-7 … 3.5e-6 (world units, the arm is 1.25 long).
    EXPECT_GT(e.before.rms, 4e-4);
    EXPECT_LT(e.solved.rms, 4e-6);
    // The fitted rig bound and evaluated at the pose (its RBFs in float) reaches what the solve did.
    EXPECT_LT(e.after.rms, 5e-3 * e.before.rms);  // ~1/800 measured
    EXPECT_NEAR(e.after.rms, e.solved.rms, 0.05 * e.solved.rms + 1e-7);
    ASSERT_EQ(e.error_before.size(), arm.rig.vertex_count);
    ASSERT_EQ(e.error_after.size(), arm.rig.vertex_count);
    // The per-vertex errors are the summary's, over the diagonal.
    const float max_before = *std::max_element(e.error_before.begin(), e.error_before.end());
    const float max_after = *std::max_element(e.error_after.begin(), e.error_after.end());
    EXPECT_NEAR(max_before, e.before.max / o.diagonal, 1e-6 * max_before);
    EXPECT_NEAR(max_after, e.after.max / o.diagonal, 1e-4 * max_after + 1e-9);
    EXPECT_TRUE(e.converged) << e.termination;
  }
  // The job fitted against the definition it was given.
  EXPECT_EQ(o.from_text, rig::RigDefinitionToJson(arm.definition));
}

TEST(FitJob, CancelStopsTheFitAndGivesNothing) {
  Arm arm;
  const rig::FitTargets targets = rig::ReadFitTargets(AssetsDir() / "fit" / "targets.json");
  viewer::FitJob job(arm.character.scene, GltfAsset("arm.glb"), arm.definition, arm.rig, targets);
  job.Cancel();
  job.Wait();
  EXPECT_TRUE(job.outcome().cancelled);
  EXPECT_TRUE(job.outcome().examples.empty());
  EXPECT_TRUE(job.outcome().fitted.correctives.empty());
  EXPECT_EQ(job.progress().stage, "cancelled");
}

TEST(FitJob, TheIterationCallbackReportsEveryIterationAndStopsTheSolve) {
  Arm arm;
  rig::FitTargets targets = rig::ReadFitTargets(AssetsDir() / "fit" / "targets.json");
  const rig::ResolvedFitExample e =
      rig::ResolveFitExample(arm.character.scene, GltfAsset("arm.glb"), targets, 3, arm.rig.skinning, arm.rig.vertex_count, arm.runner);
  std::vector<rig::FitIteration> seen;
  targets.options.outer_iterations = 1;
  targets.options.on_iteration = [&](const rig::FitIteration& it) {
    seen.push_back(it);
    return true;
  };
  const rig::FitResult full = rig::FitCorrectives(arm.rig, e.locals, e.target, targets.options, arm.runner);
  EXPECT_FALSE(full.summary.cancelled);
  // Ceres calls back at the start (iteration 0) and after each iteration.
  ASSERT_EQ(static_cast<int>(seen.size()), full.summary.iterations + 1);
  for (std::size_t i = 0; i < seen.size(); ++i) EXPECT_EQ(seen[i].iteration, static_cast<int>(i));
  EXPECT_LT(seen.back().cost, seen.front().cost);
  EXPECT_NEAR(seen.back().cost, full.summary.final_cost, 1e-12 + 1e-9 * full.summary.final_cost);

  // Stopped at the first call: nothing is solved.
  targets.options.on_iteration = [](const rig::FitIteration&) { return false; };
  const rig::FitResult stopped = rig::FitCorrectives(arm.rig, e.locals, e.target, targets.options, arm.runner);
  EXPECT_TRUE(stopped.summary.cancelled);
  EXPECT_FALSE(stopped.summary.converged);
  EXPECT_EQ(stopped.summary.termination, "USER_FAILURE");
  EXPECT_GT(stopped.after.rms, 100.0 * full.after.rms);
}

TEST(FitJob, ATargetOfTheWrongSizeIsAnErrorNamingTheTargetsFile) {
  Arm arm;
  const fs::path dir = TempDir("fit_job_short");
  // bend30.obj without its last vertex.
  std::string obj = ReadText(AssetsDir() / "fit" / "bend30.obj"), kept;
  std::vector<std::string> lines;
  for (std::size_t a = 0, b; a < obj.size(); a = b + 1) {
    b = obj.find('\n', a);
    if (b == std::string::npos) b = obj.size();
    lines.push_back(obj.substr(a, b - a));
  }
  std::size_t last_v = 0;
  for (std::size_t i = 0; i < lines.size(); ++i)
    if (lines[i].rfind("v ", 0) == 0) last_v = i;
  for (std::size_t i = 0; i < lines.size(); ++i)
    if (i != last_v && lines[i].rfind("f ", 0) != 0) kept += lines[i] + "\n";
  WriteText(dir / "short.obj", kept);
  fs::copy_file(AssetsDir() / "fit" / "bend30.pose.json", dir / "bend30.pose.json", fs::copy_options::overwrite_existing);
  WriteText(dir / "t.json", R"({"examples": [{"name": "short", "pose": "bend30.pose.json", "target": "short.obj"}]})");
  const rig::FitTargets targets = rig::ReadFitTargets(dir / "t.json");
  viewer::FitJob job(arm.character.scene, GltfAsset("arm.glb"), arm.definition, arm.rig, targets);
  job.Wait();
  const std::string& error = job.outcome().error;
  EXPECT_NE(error.find((dir / "t.json").string() + ": examples[0].target: "), std::string::npos) << error;
  EXPECT_NE(error.find("has 657 vertices, the character's skin 658"), std::string::npos) << error;
  EXPECT_TRUE(job.outcome().examples.empty());
}

}  // namespace
}  // namespace exo::test
