#include "app/command.h"

#include "app/document.h"

namespace exo::viewer {

bool SetSpecValue::Do(Document& doc, std::string* error) {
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

}  // namespace exo::viewer
