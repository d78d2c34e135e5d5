#include "app/command.h"

#include "app/document.h"

namespace exo::viewer {

bool SetSpecValue::Do(Document& doc, std::string* error) {
  if (!pointer_.empty() && pointer_.back() == "-") {
    // An append ("/deformers/-"): from now on the element it adds, so that Undo removes it.
    const nlohmann::json parent = doc.SpecValue(pointer_.parent_pointer());
    if (parent.is_array()) pointer_ = pointer_.parent_pointer() / parent.size();
  }
  const nlohmann::json current = doc.SpecValue(pointer_);
  if (!existed_ && before_.is_null()) {
    existed_ = doc.spec().contains(pointer_);
    before_ = current;
  }
  return doc.ReplaceSpecValue(pointer_, after_, error);
}

void SetSpecValue::Undo(Document& doc) {
  std::string ignored;  // the state before was valid, so restoring it cannot fail
  doc.ReplaceSpecValue(pointer_, existed_ ? std::optional<nlohmann::json>(before_) : std::nullopt, &ignored);
}

bool SetSpecValue::MergeWith(const Command& next) {
  const auto* n = dynamic_cast<const SetSpecValue*>(&next);
  if (!n || n->pointer_ != pointer_) return false;
  after_ = n->after_;
  return true;
}

bool SetJointRotation::Do(Document& doc, std::string* error) {
  if (!doc.scene() || joint_ < 0 || joint_ >= doc.scene()->skeleton.joint_count()) {
    if (error) *error = "no joint " + std::to_string(joint_);
    return false;
  }
  if (!captured_) {
    const auto& posed = doc.posed_joints();
    if (const auto it = posed.find(joint_); it != posed.end()) before_ = it->second;
    captured_ = true;
  }
  doc.ReplaceJointRotation(joint_, after_);
  return true;
}

void SetJointRotation::Undo(Document& doc) { doc.ReplaceJointRotation(joint_, before_); }

bool SetJointRotation::MergeWith(const Command& next) {
  const auto* n = dynamic_cast<const SetJointRotation*>(&next);
  if (!n || n->joint_ != joint_) return false;
  after_ = n->after_;
  return true;
}

bool ResetPose::Do(Document& doc, std::string* error) {
  if (!doc.scene()) {
    if (error) *error = "this model has no skeleton";
    return false;
  }
  before_ = doc.posed_joints();
  doc.ReplacePosedJoints({});
  return true;
}

void ResetPose::Undo(Document& doc) { doc.ReplacePosedJoints(before_); }

bool SetPose::Do(Document& doc, std::string* error) {
  if (!doc.scene()) {
    if (error) *error = "this model has no skeleton";
    return false;
  }
  before_ = doc.posed_joints();
  doc.ReplacePosedJoints(after_);
  return true;
}

void SetPose::Undo(Document& doc) { doc.ReplacePosedJoints(before_); }

}  // namespace exo::viewer
