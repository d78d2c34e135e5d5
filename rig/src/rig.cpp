// exo_rig: the skeleton runtime lands here (see issues).
#include "exo/rig/version.h"
