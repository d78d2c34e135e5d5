// viewer/platform/sanitizer_support.h — making LeakSanitizer reports about the GL driver readable.
//
// Mesa's driver (swrast_dri.so, LLVM, libxml2, ...) keeps a few allocations until exit by design
// and is dlclose()d before LeakSanitizer looks, which then names their stacks "<unknown module>"
// and no suppression (.ci/lsan.supp) can match them. In sanitizer builds the viewer marks every
// library loaded once the GL context exists as RTLD_NODELETE, so the leak report names the
// libraries and the suppressions apply. No effect in other builds.
#pragma once

namespace exo::viewer {

void KeepLoadedLibrariesForLeakReports();

}  // namespace exo::viewer
