#include "exo/rig/skeleton.h"

#include "exo/core/job.h"

namespace exo::rig {

bool Skeleton::IsValid(std::string* error) const {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  if (names.size() != parents.size() || rest.size() != parents.size())
    return fail("names, parents and rest differ in size");
  for (std::size_t j = 0; j < parents.size(); ++j)
    if (parents[j] < -1 || parents[j] >= static_cast<std::int32_t>(j))
      return fail("joint " + std::to_string(j) + ": parent " + std::to_string(parents[j]) +
                  " does not come before it");
  return true;
}

std::int32_t Skeleton::Find(const std::string& name) const {
  for (std::size_t j = 0; j < names.size(); ++j)
    if (names[j] == name) return static_cast<std::int32_t>(j);
  return -1;
}

bool LocalToModelJob::Validate(const char** reason) const {
  using core::Fail;
  if (!skeleton) return Fail(reason, "skeleton: null");
  const std::size_t n = skeleton->parents.size();
  if (locals.size() != n) return Fail(reason, "locals: size differs from the skeleton's joint count");
  if (out_models.size() != n) return Fail(reason, "out_models: size differs from the skeleton's joint count");
  return true;
}

bool LocalToModelJob::Run() const {
  if (!Validate()) return false;
  const auto& parents = skeleton->parents;
  for (std::size_t j = 0; j < parents.size(); ++j) {
    const Eigen::Matrix4f local = locals[j].Matrix();
    const std::int32_t p = parents[j];
    out_models[j] = (p < 0 ? root : out_models[static_cast<std::size_t>(p)]) * local;
  }
  return true;
}

}  // namespace exo::rig
