// viewer/app/command.h — edits as commands, so every edit can be undone and redone.
//
// A Command changes the document (Do) and can take the change back (Undo). Consecutive commands on
// the same target may merge (a slider drag is one undo step, not a hundred).
#pragma once

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <map>
#include <memory>
#include <optional>
#include <string>

namespace exo::viewer {

class Document;

class Command {
 public:
  virtual ~Command() = default;
  /// What the undo menu shows ("Edit deformers/0/scale").
  virtual std::string label() const = 0;
  /// Applies the edit; false (document unchanged, reason in *error) when the result is invalid.
  virtual bool Do(Document& doc, std::string* error) = 0;
  /// Takes the edit back; only called after a successful Do.
  virtual void Undo(Document& doc) = 0;
  /// Absorbs `next` (already done) into this command when both edit the same thing; true if merged.
  virtual bool MergeWith(const Command& /*next*/) { return false; }
};

/// Replaces the value at a JSON pointer of the deformer spec (`/deformers/0/scale`), or inserts it
/// when absent. Every deformer parameter edit, from a slider or a dragged control point, is one.
/// A pointer ending in "-" appends to its array: the command then edits (and its Undo removes)
/// the element it added.
class SetSpecValue final : public Command {
 public:
  SetSpecValue(nlohmann::json::json_pointer pointer, nlohmann::json value)
      : pointer_(std::move(pointer)), after_(std::move(value)) {}
  std::string label() const override { return "Edit " + pointer_.to_string(); }
  bool Do(Document& doc, std::string* error) override;
  void Undo(Document& doc) override;
  bool MergeWith(const Command& next) override;

 private:
  nlohmann::json::json_pointer pointer_;
  nlohmann::json before_, after_;
  bool existed_ = false;
};

/// Poses a joint: its local rotation (a unit quaternion) replaces the animation's.
class SetJointRotation final : public Command {
 public:
  SetJointRotation(int joint, const Eigen::Quaternionf& rotation) : joint_(joint), after_(rotation.normalized()) {}
  std::string label() const override { return "Rotate joint " + std::to_string(joint_); }
  bool Do(Document& doc, std::string* error) override;
  void Undo(Document& doc) override;
  bool MergeWith(const Command& next) override;

 private:
  int joint_;
  Eigen::Quaternionf after_;
  std::optional<Eigen::Quaternionf> before_;
  bool captured_ = false;
};

/// Removes every joint rotation the user set (back to the animation or the rest pose).
class ResetPose final : public Command {
 public:
  std::string label() const override { return "Reset pose"; }
  bool Do(Document& doc, std::string* error) override;
  void Undo(Document& doc) override;

 private:
  std::map<int, Eigen::Quaternionf> before_;
};

/// Replaces every joint rotation the user set with `after` (posing the character at a fit
/// example's pose, say).
class SetPose final : public Command {
 public:
  SetPose(std::string label, std::map<int, Eigen::Quaternionf> after) : label_(std::move(label)), after_(std::move(after)) {}
  std::string label() const override { return label_; }
  bool Do(Document& doc, std::string* error) override;
  void Undo(Document& doc) override;

 private:
  std::string label_;
  std::map<int, Eigen::Quaternionf> before_, after_;
};

}  // namespace exo::viewer
