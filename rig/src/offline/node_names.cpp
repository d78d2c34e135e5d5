#include "exo/rig/offline/node_names.h"

namespace exo::rig {

long long NodeNames::ParseIndex(std::string_view r) {
  constexpr std::string_view kHead = "nodes[";
  if (r.size() < kHead.size() + 2 || r.substr(0, kHead.size()) != kHead || r.back() != ']') return -1;
  const std::string_view digits = r.substr(kHead.size(), r.size() - kHead.size() - 1);
  if (digits.empty() || digits.size() > 9 || (digits.size() > 1 && digits[0] == '0')) return -1;
  long long n = 0;
  for (char c : digits) {
    if (c < '0' || c > '9') return -1;
    n = 10 * n + (c - '0');
  }
  return n;
}

NodeNames::NodeNames(const Scene& scene) {
  const Skeleton& sk = scene.skeleton;
  const std::size_t J = static_cast<std::size_t>(sk.joint_count());
  // A scene made in code may leave the node maps empty: node j is joint j.
  node_of_joint_ = scene.node_of_joint;
  joint_of_node_ = scene.joint_of_node;
  if (node_of_joint_.size() != J) {
    node_of_joint_.resize(J);
    joint_of_node_.assign(J, -1);
    for (std::size_t j = 0; j < J; ++j) node_of_joint_[j] = joint_of_node_[j] = static_cast<std::int32_t>(j);
  }
  for (std::size_t j = 0; j < J; ++j)
    if (!sk.names[j].empty()) by_name_[sk.names[j]].push_back(static_cast<std::int32_t>(j));
  references_.resize(J);
  for (std::size_t j = 0; j < J; ++j) {
    const std::string& n = sk.names[j];
    const bool own = !n.empty() && by_name_[n].size() == 1 && ParseIndex(n) < 0;
    if (own) {
      references_[j] = n;
    } else {
      references_[j] = "nodes[";
      references_[j] += std::to_string(node_of_joint_[j]);
      references_[j] += ']';
    }
  }
}

std::int32_t NodeNames::Find(std::string_view reference, std::string* why) const {
  auto fail = [&](std::string message) {
    if (why) *why = std::move(message);
    return -1;
  };
  if (reference.empty()) return fail("a joint is required (a glTF node name, or nodes[N])");
  if (const long long n = ParseIndex(reference); n >= 0) {
    if (n >= static_cast<long long>(joint_of_node_.size()) || joint_of_node_[static_cast<std::size_t>(n)] < 0)
      return fail("no node " + std::string(reference) + " (the character has " + std::to_string(joint_of_node_.size()) + " nodes)");
    return joint_of_node_[static_cast<std::size_t>(n)];
  }
  const auto it = by_name_.find(reference);
  if (it == by_name_.end()) return fail("no node named \"" + std::string(reference) + "\"");
  if (it->second.size() > 1) {
    std::string message = "\"";
    message += reference;
    message += "\" names " + std::to_string(it->second.size()) + " nodes (";
    for (std::size_t i = 0; i < it->second.size(); ++i) {
      if (i) message += ", ";
      message += references_[static_cast<std::size_t>(it->second[i])];
    }
    message += "); refer to one as nodes[N]";
    return fail(std::move(message));
  }
  return it->second.front();
}

}  // namespace exo::rig
