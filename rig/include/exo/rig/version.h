// exo/rig/version.h — the library version.
#pragma once

namespace exo {

inline constexpr const char* kVersion = "0.1.0";

}  // namespace exo
