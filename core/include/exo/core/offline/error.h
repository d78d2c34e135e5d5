// exo/core/offline/error.h — the error channel for bad user data in offline code.
//
// Offline code (readers, binders, solvers) reports bad input by throwing InputError with a message
// that already names the file and the place in it: `mesh.obj:12: face index 40 out of range (30
// vertices)`, `spec.json: deformers[1].rate: expected a number`. Tools catch it and exit with code 2.
// Programmer errors are asserts. The runtime (exo/core/*.h outside offline/) throws nothing.
#pragma once

#include <stdexcept>
#include <string>

namespace exo::core {

class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& message) : std::runtime_error(message) {}
};

}  // namespace exo::core
