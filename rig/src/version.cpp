#include "exo/core/version.h"

namespace exo::rig {

const char* LibraryVersion() { return EXO_VERSION_STRING; }

}  // namespace exo::rig
