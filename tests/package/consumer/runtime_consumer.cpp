// What an engine writes against the installed runtime: exoskin::rig (and exoskin::core through it),
// nothing else. Tapers three points and skins one vertex between two joints, on a thread pool, and
// checks each result against its formula; checks that headers and libraries have the package's
// version. Exit code 0 when everything holds.
#include <exo/core/job.h>
#include <exo/core/parallel.h>
#include <exo/core/taper.h>
#include <exo/core/version.h>
#include <exo/rig/skinning.h>

#include <Eigen/Geometry>

#include <array>
#include <cstdio>
#include <cstring>

namespace {

int failures = 0;

void Check(bool ok, const char* what) {
  std::printf("%s: %s\n", ok ? "ok" : "FAILED", what);
  if (!ok) ++failures;
}

bool Near(const exo::core::Vec3f& a, const exo::core::Vec3f& b) { return (a - b).norm() < 1e-6f; }

}  // namespace

int main() {
  Check(std::strcmp(exo::kVersion, EXPECTED_VERSION) == 0, "exo/core/version.h has the package's version");
  Check(std::strcmp(exo::core::LibraryVersion(), exo::kVersion) == 0, "exo_core was built as that version");
  Check(std::strcmp(exo::rig::LibraryVersion(), exo::kVersion) == 0, "exo_rig was built as that version");
  std::printf("exoskin %s\n", exo::kVersion);

  exo::core::ThreadPool pool(2);

  // Taper along z over [0, 1] from scale 1 to 0.5: s(z) = 1 − z/2 scales x and y.
  exo::core::TaperParams taper;
  taper.z0 = 0.0f;
  taper.z1 = 1.0f;
  taper.s0 = 1.0f;
  taper.s1 = 0.5f;
  const std::array<exo::core::Vec3f, 3> in = {exo::core::Vec3f(1, 2, 0.5f), exo::core::Vec3f(1, 0, 0),
                                              exo::core::Vec3f(0, 1, 1)};
  std::array<exo::core::Vec3f, 3> out;
  out.fill(exo::core::Vec3f::Constant(-99.0f));
  exo::core::TaperJob taper_job;
  taper_job.params = &taper;
  taper_job.in_positions = in;
  taper_job.out_positions = out;
  Check(exo::core::RunParallel(taper_job, pool, 1), "the taper job runs on a thread pool");
  Check(Near(out[0], exo::core::Vec3f(0.75f, 1.5f, 0.5f)) && Near(out[1], exo::core::Vec3f(1, 0, 0)) &&
            Near(out[2], exo::core::Vec3f(0, 0.5f, 1)),
        "taper: (x, y, z) -> (s(z) x, s(z) y, z)");

  // LBS of (1, 0, 0) with weights 0.25 on the identity and 0.75 on a joint moved by (0, 1, 0) and
  // turned 90 degrees about z: 0.25 (1, 0, 0) + 0.75 ((0, 1, 0) + (0, 1, 0)) = (0.25, 1.5, 0).
  std::array<Eigen::Matrix4f, 2> world_from_bind;
  world_from_bind[0].setIdentity();
  Eigen::Affine3f moved = Eigen::Translation3f(0, 1, 0) * Eigen::AngleAxisf(static_cast<float>(EIGEN_PI / 2), Eigen::Vector3f::UnitZ());
  world_from_bind[1] = moved.matrix();
  const std::array<std::uint16_t, 2> joints = {0, 1};
  const std::array<float, 2> weights = {0.25f, 0.75f};
  const std::array<exo::core::Vec3f, 1> bind = {exo::core::Vec3f(1, 0, 0)};
  std::array<exo::core::Vec3f, 1> skinned = {exo::core::Vec3f::Constant(-99.0f)};
  exo::rig::SkinningJob skin;
  skin.world_from_bind = world_from_bind;
  skin.influences = 2;
  skin.joints = joints;
  skin.weights = weights;
  skin.in_positions = bind;
  skin.out_positions = skinned;
  Check(exo::core::RunParallel(skin, pool), "the skinning job runs");
  Check(Near(skinned[0], exo::core::Vec3f(0.25f, 1.5f, 0.0f)), "LBS: sum of w_j M_j p");

  std::printf("%s\n", failures == 0 ? "runtime consumer: all checks hold" : "runtime consumer: checks failed");
  return failures == 0 ? 0 : 1;
}
