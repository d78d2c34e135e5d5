#include "exo/core/version.h"

namespace exo::core {

const char* LibraryVersion() { return EXO_VERSION_STRING; }

}  // namespace exo::core
