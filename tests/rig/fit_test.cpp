// Fitting correctives (exo/rig/offline/fit.h) and pose-space correctives at run time: the Jacobian
// against finite differences of the rig, the Ceres solve against the closed-form least-norm
// solution (full rank and rank deficient), known offsets recovered, RBF interpolation exact at the
// examples and zero at the rest.
#include <gtest/gtest.h>

#include <Eigen/QR>
#include <Eigen/SVD>

#include <iostream>

#include <cmath>
#include <numbers>
#include <random>

#include "exo/core/offline/error.h"
#include "exo/rig/offline/fit.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/rig.h"
#include "rig/rig_test_util.h"

namespace exo::rig {
namespace {

using core::Vec3f;
using Eigen::Vector3d;
using test::MakeTubeArmScene;
using test::TubeArm;
using test::TubeJointLattice;

Eigen::Quaternionf AboutZ(float degrees) {
  return Eigen::Quaternionf(Eigen::AngleAxisf(degrees * std::numbers::pi_v<float> / 180.0f, Eigen::Vector3f::UnitZ()));
}

// A coarse tube (few vertices, so that the dense B stays small) with an elbow lattice; `reach_out`
// makes a wrist lattice run past the end of the arm, so that its last planes reach no vertex.
struct Case {
  TubeArm arm;
  Scene scene;
  RigDefinition def;
};
Case SmallCase(bool reach_out, bool contact) {
  Case c;
  c.arm.ring_step = 0.1f;
  c.arm.sides = 12;
  c.scene = MakeTubeArmScene(c.arm);
  c.def.source = "fit.rig.json";
  LayerDef elbow = TubeJointLattice(c.arm, "elbow", c.arm.elbow);
  // Trilinear across the tube (a 3 × 3 cross-section has corner points the round skin barely
  // reaches, which leaves B badly conditioned), cubic along it.
  elbow.lattice.divisions = {1, 1, 5};
  elbow.lattice.degree = {1, 1, 3};
  elbow.contact = elbow.preserve_volume = contact;
  c.def.layers.push_back(elbow);
  if (reach_out) {
    LayerDef wrist = TubeJointLattice(c.arm, "wrist", c.arm.wrist, 4.0f);
    wrist.lattice.divisions = {1, 1, 8};
    wrist.lattice.degree = {1, 1, 2};
    wrist.contact = wrist.preserve_volume = contact;
    c.def.layers.push_back(wrist);
  }
  return c;
}

std::vector<Transform> Bent(const Scene& scene, float elbow, float wrist) {
  std::vector<Transform> locals = scene.skeleton.rest;
  locals[1].rotation = AboutZ(elbow);
  locals[2].rotation = AboutZ(wrist);
  return locals;
}

Eigen::MatrixXd Dense(const RigLinearization& m) { return Eigen::MatrixXd(m.jacobian); }

Eigen::VectorXd Flat(const std::vector<Vector3d>& v) {
  Eigen::VectorXd x(static_cast<Eigen::Index>(3 * v.size()));
  for (std::size_t i = 0; i < v.size(); ++i) x.segment<3>(static_cast<Eigen::Index>(3 * i)) = v[i];
  return x;
}

std::vector<Vector3d> Perturbed(const std::vector<Vector3d>& x, double amount, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-amount, amount);
  std::vector<Vector3d> out = x;
  for (Vector3d& p : out) p += Vector3d(u(rng), u(rng), u(rng));
  return out;
}

TEST(Fit, JacobianMatchesFiniteDifferencesOfTheRig) {
  const Case c = SmallCase(true, false);
  core::SerialRunner serial;
  const Rig rig = BuildRig(c.scene, c.def, {}, serial);
  const std::vector<Transform> locals = Bent(c.scene, 50.0f, -30.0f);
  RigLinearization m;
  ASSERT_TRUE(LinearizeRig(rig, locals, {}, serial, &m));
  const Eigen::MatrixXd B = Dense(m);
  const double h = 0.05;
  double worst = 0.0;
  for (std::size_t k = 0; k < rig.point_count(); k += 7)
    for (int a = 0; a < 3; ++a) {
      std::vector<Vector3d> g(rig.point_count(), Vector3d::Zero());
      g[k][a] = h;
      RigLinearization moved;
      ASSERT_TRUE(LinearizeRig(rig, locals, g, serial, &moved));
      const Eigen::VectorXd column = (Flat(moved.positions) - Flat(m.positions)) / h;
      worst = std::max(worst, (column - B.col(static_cast<Eigen::Index>(3 * k + a))).cwiseAbs().maxCoeff());
    }
  EXPECT_LT(worst, 1e-4);  // float evaluation of the rig over a step of 0.05
}

// The least-norm solution of min ‖B δ − (x̂ − x)‖ in closed form, and the Ceres fit with every
// regulariser off.
void ExpectLeastNorm(const Case& c, bool expect_unreached) {
  core::SerialRunner serial;
  const Rig rig = BuildRig(c.scene, c.def, {}, serial);
  const std::vector<Transform> locals = Bent(c.scene, 60.0f, 35.0f);
  RigLinearization m;
  ASSERT_TRUE(LinearizeRig(rig, locals, {}, serial, &m));
  const std::vector<Vector3d> target = Perturbed(m.positions, 0.05, 7);
  const Eigen::MatrixXd B = Dense(m);
  std::size_t unreached = 0;
  for (Eigen::Index k = 0; k < B.cols(); ++k) unreached += B.col(k).squaredNorm() == 0.0;
  if (expect_unreached)
    EXPECT_GT(unreached, 0u);
  else
    EXPECT_EQ(unreached, 0u);
  Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(B);
  const Eigen::VectorXd delta = cod.solve(Flat(target) - Flat(m.positions));
  if (expect_unreached) {
    EXPECT_LT(cod.rank(), B.cols()) << "rank deficient";
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(B);
  std::cout << "B " << B.rows() << " x " << B.cols() << ", rank " << cod.rank() << ", σ max " << svd.singularValues()(0)
            << ", smallest non-zero σ " << svd.singularValues()(cod.rank() - 1) << "\n";

  FitOptions options;  // every regulariser off
  options.linear_solver = FitLinearSolver::kSparseNormalCholesky;
  const FitResult fit = FitLinearized(rig, m, target, options);
  EXPECT_TRUE(fit.summary.converged) << fit.summary.report;
  const Eigen::VectorXd gamma = Flat(fit.offsets);
  EXPECT_LT((gamma - delta).norm(), 1e-6 * delta.norm()) << "iterations " << fit.summary.iterations << ": " << fit.summary.report;
  EXPECT_LT(fit.after.rms, fit.before.rms);
}

TEST(Fit, WithoutRegularisersItIsTheLeastNormSolution) { ExpectLeastNorm(SmallCase(false, false), false); }
TEST(Fit, WithoutRegularisersItIsTheLeastNormSolutionWhenPointsReachNoVertex) { ExpectLeastNorm(SmallCase(true, false), true); }

// Rings of skin sparser than the lattice's control planes: B has a null space among reached
// points (not only zero columns), where only the least-norm solution is the answer.
TEST(Fit, WithoutRegularisersItIsTheLeastNormSolutionWhenTheSkinIsSparse) {
  Case c = SmallCase(true, false);
  c.arm.ring_step = 0.5f;
  c.scene = MakeTubeArmScene(c.arm);
  ExpectLeastNorm(c, true);
}

TEST(Fit, OffsetsThatMadeTheTargetAreRecovered) {
  for (bool contact : {false, true}) {
    const Case c = SmallCase(true, contact);
    core::SerialRunner serial;
    const Rig rig = BuildRig(c.scene, c.def, {}, serial);
    const std::vector<Transform> locals = Bent(c.scene, 70.0f, 20.0f);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-0.05, 0.05);
    std::vector<Vector3d> truth(rig.point_count());
    for (Vector3d& g : truth) g = Vector3d(u(rng), u(rng), u(rng));
    RigLinearization made;
    ASSERT_TRUE(LinearizeRig(rig, locals, truth, serial, &made));
    FitOptions options;
    const FitResult fit = FitCorrectives(rig, locals, made.positions, options, serial);
    EXPECT_GT(fit.before.rms, 1e-3);
    // Without contacts the model is exact and the target is reached; the contact stage is outside
    // the linear model (outer iterations re-linearise), so there it gets most of the way.
    if (contact)
      EXPECT_LT(fit.after.rms, 0.2 * fit.before.rms) << fit.summary.report;
    else
      EXPECT_LT(fit.after.rms, 1e-5) << fit.summary.report;
  }
}

TEST(Fit, RegularisersShrinkAndSmoothTheOffsets) {
  const Case c = SmallCase(false, false);
  core::SerialRunner serial;
  const Rig rig = BuildRig(c.scene, c.def, {}, serial);
  const std::vector<Transform> locals = Bent(c.scene, 60.0f, 0.0f);
  RigLinearization m;
  ASSERT_TRUE(LinearizeRig(rig, locals, {}, serial, &m));
  const std::vector<Vector3d> target = Perturbed(m.positions, 0.05, 11);
  FitOptions plain, shrunk, smooth;
  shrunk.magnitude = 1.0;
  smooth.smoothness = 1.0;
  const FitResult a = FitLinearized(rig, m, target, plain), b = FitLinearized(rig, m, target, shrunk),
                  s = FitLinearized(rig, m, target, smooth);
  EXPECT_LT(Flat(b.offsets).norm(), 0.9 * Flat(a.offsets).norm());
  auto roughness = [&](const std::vector<Vector3d>& g) {
    double sum = 0.0;
    const core::FfdLattice& l = rig.layers[0].ffd->lattice;
    for (int i = 0; i <= l.divisions[0]; ++i)
      for (int j = 0; j <= l.divisions[1]; ++j)
        for (int k = 0; k < l.divisions[2]; ++k) sum += (g[static_cast<std::size_t>(l.Index(i, j, k + 1))] - g[static_cast<std::size_t>(l.Index(i, j, k))]).squaredNorm();
    return sum;
  };
  EXPECT_LT(roughness(s.offsets), 0.5 * roughness(a.offsets));
  EXPECT_GE(b.after.rms, a.after.rms - 1e-12);
}

// A target made by known offsets, with a few vertices thrown far off (a scan's outliers): Huber's
// loss keeps the rest of the skin close to the truth, the squared loss does not.
TEST(Fit, HuberLossIgnoresOutliers) {
  const Case c = SmallCase(false, false);
  core::SerialRunner serial;
  const Rig rig = BuildRig(c.scene, c.def, {}, serial);
  const std::vector<Transform> locals = Bent(c.scene, 50.0f, 0.0f);
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-0.03, 0.03);
  std::vector<Vector3d> truth(rig.point_count());
  for (Vector3d& g : truth) g = Vector3d(u(rng), u(rng), u(rng));
  RigLinearization m, made;
  ASSERT_TRUE(LinearizeRig(rig, locals, {}, serial, &m));
  ASSERT_TRUE(LinearizeRig(rig, locals, truth, serial, &made));
  std::vector<Vector3d> target = made.positions;
  std::vector<char> outlier(target.size(), 0);
  for (std::size_t v = 0; v < target.size(); ++v) {
    if (m.jacobian.row(static_cast<Eigen::Index>(3 * v)).norm() == 0.0 || v % 37 != 0) continue;
    target[v] += Vector3d(0.5, -0.4, 0.3);
    outlier[v] = 1;
  }
  FitOptions squared, huber;
  huber.huber = 0.01;
  auto inlier_rms = [&](const FitOptions& o) {
    const FitResult fit = FitCorrectives(rig, locals, target, o, serial);
    RigLinearization at;
    EXPECT_TRUE(LinearizeRig(rig, locals, fit.offsets, serial, &at));
    double sum = 0.0;
    std::size_t n = 0;
    for (std::size_t v = 0; v < target.size(); ++v)
      if (!outlier[v]) {
        sum += (at.positions[v] - made.positions[v]).squaredNorm();
        ++n;
      }
    return std::sqrt(sum / static_cast<double>(n));
  };
  const double plain = inlier_rms(squared), robust = inlier_rms(huber);
  EXPECT_LT(robust, 0.1 * plain) << "squared loss " << plain << ", Huber " << robust;
}

TEST(Fit, BadTargetsAreInputErrors) {
  const Case c = SmallCase(false, false);
  core::SerialRunner serial;
  const Rig rig = BuildRig(c.scene, c.def, {}, serial);
  std::vector<Vector3d> target(rig.vertex_count - 1, Vector3d::Zero());
  EXPECT_THROW(FitCorrectives(rig, c.scene.skeleton.rest, target, {}, serial, "t.obj"), core::InputError);
  target.assign(rig.vertex_count, Vector3d::Zero());
  target[3].x() = NAN;
  EXPECT_THROW(FitCorrectives(rig, c.scene.skeleton.rest, target, {}, serial, "t.obj"), core::InputError);
  FitOptions options;
  options.layers = {"nope"};
  target[3].x() = 0.0;
  EXPECT_THROW(FitCorrectives(rig, c.scene.skeleton.rest, target, options, serial, "t.obj"), core::InputError);
}

// Pose-space correctives: a set over the elbow with the rest and two bent examples.
RigDefinition WithCorrective(const Case& c, RbfKernel kernel, std::vector<std::vector<Vector3d>>* offsets) {
  RigDefinition def = c.def;
  CorrectiveDef cd;
  cd.layer = def.layers[0].name;
  cd.joints = {"elbow"};
  cd.kernel = kernel;
  cd.radius = 0.8;
  const std::size_t n = 2 * 2 * 6;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  for (float angle : {0.0f, 45.0f, 90.0f, -30.0f}) {
    const std::vector<Transform> locals = Bent(c.scene, angle, 0.0f);
    const std::vector<std::int32_t> joints{1};
    cd.features.push_back(PoseFeatures(c.scene.skeleton, locals, joints));
    std::vector<Vector3d> o(n, Vector3d::Zero());
    if (angle != 0.0f)
      for (Vector3d& g : o) g = Vector3d(u(rng), u(rng), u(rng));
    cd.offsets.push_back(o);
  }
  *offsets = cd.offsets;
  def.correctives.push_back(cd);
  return def;
}

TEST(Fit, PoseSpaceCorrectivesReproduceTheExamplesAndVanishAtRest) {
  const Case c = SmallCase(false, false);
  core::SerialRunner serial;
  for (RbfKernel kernel : {RbfKernel::kLinear, RbfKernel::kCubic, RbfKernel::kGaussian}) {
    std::vector<std::vector<Vector3d>> offsets;
    const Rig rig = BuildRig(c.scene, WithCorrective(c, kernel, &offsets), {}, serial);
    ASSERT_EQ(rig.correctives.size(), 1u);
    RigInstance in;
    in.Resize(rig);
    const float angles[] = {0.0f, 45.0f, 90.0f, -30.0f};
    for (std::size_t e = 0; e < 4; ++e) {
      in.locals = Bent(c.scene, angles[e], 0.0f);
      ASSERT_TRUE(EvaluateRig(rig, in, 0.0, serial));
      double worst = 0.0;
      for (std::size_t k = 0; k < offsets[e].size(); ++k) worst = std::max(worst, (in.correctives[k].cast<double>() - offsets[e][k]).cwiseAbs().maxCoeff());
      EXPECT_LT(worst, 1e-5) << ToString(kernel) << " example " << e;
    }
    // Between the examples: bounded, and continuous.
    in.locals = Bent(c.scene, 60.0f, 0.0f);
    ASSERT_TRUE(EvaluateRig(rig, in, 0.0, serial));
    const std::vector<Vec3f> at60 = in.correctives;
    in.locals = Bent(c.scene, 60.1f, 0.0f);
    ASSERT_TRUE(EvaluateRig(rig, in, 0.0, serial));
    for (std::size_t k = 0; k < at60.size(); ++k) EXPECT_LT((in.correctives[k] - at60[k]).norm(), 1e-2f);
    // At the rest pose the skin is the rest mesh again.
    in.locals = c.scene.skeleton.rest;
    ASSERT_TRUE(EvaluateRig(rig, in, 0.0, serial));
    for (std::size_t v = 0; v < rig.vertex_count; ++v) ASSERT_LT((in.positions()[v] - rig.rest_positions[v]).norm(), 1e-5f);
    EXPECT_GT(rig.bytes(), 0u);
    std::string why;
    EXPECT_TRUE(rig.IsValid(&why)) << why;
  }
}

TEST(Fit, TheRigChecksItsCorrectives) {
  const Case c = SmallCase(false, false);
  core::SerialRunner serial;
  std::vector<std::vector<Vector3d>> offsets;
  Rig rig = BuildRig(c.scene, WithCorrective(c, RbfKernel::kLinear, &offsets), {}, serial);
  std::string why;
  ASSERT_TRUE(rig.IsValid(&why)) << why;
  rig.correctives[0].weights.pop_back();
  EXPECT_FALSE(rig.IsValid(&why));
  rig.correctives[0].weights.push_back(Vec3f::Zero());
  rig.correctives[0].joints[0] = 99;
  EXPECT_FALSE(rig.IsValid(&why));
}

}  // namespace
}  // namespace exo::rig
