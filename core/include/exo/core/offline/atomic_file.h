// exo/core/offline/atomic_file.h — outputs that are never half written.
#pragma once

#include <filesystem>
#include <functional>
#include <ostream>
#include <string>

namespace exo::core {

/// Writes a file through a temporary beside it (same folder, so the rename is atomic) and renames
/// it over `path` only when `write` returns without throwing and the stream flushed cleanly.
/// On any failure the temporary is removed, `path` is left as it was, and InputError is thrown
/// naming `path`.
void WriteFileAtomically(const std::filesystem::path& path,
                         const std::function<void(std::ostream&)>& write);

/// The same for content already in memory.
void WriteFileAtomically(const std::filesystem::path& path, const std::string& content);

/// Reads a whole file; InputError naming it when it cannot be read.
std::string ReadFile(const std::filesystem::path& path);

}  // namespace exo::core
