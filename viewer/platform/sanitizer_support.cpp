#include "platform/sanitizer_support.h"

#include <cstddef>

#if defined(__SANITIZE_ADDRESS__)
#include <dlfcn.h>
#include <link.h>
#endif

namespace exo::viewer {

void KeepLoadedLibrariesForLeakReports() {
#if defined(__SANITIZE_ADDRESS__)
  dl_iterate_phdr(
      [](dl_phdr_info* info, std::size_t, void*) -> int {
        // Re-opening a loaded library with RTLD_NOLOAD | RTLD_NODELETE only changes its flag; the
        // extra reference is never released, on purpose.
        if (info->dlpi_name && info->dlpi_name[0]) dlopen(info->dlpi_name, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
        return 0;
      },
      nullptr);
#endif
}

}  // namespace exo::viewer
