// exo_rig_offline: glTF import/export lands here (see issues).
#include "exo/rig/version.h"
