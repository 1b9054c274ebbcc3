// The version the programs report and bundles record. The values are written at build time
// (cmake/WriteVersion.cmake), so they follow the checkout without a reconfigure, and only the
// one small file that defines them recompiles when the revision changes.
#pragma once

namespace behave {
extern const char* const kVersion;      // the project version, e.g. "0.1.0"
extern const char* const kGitRevision;  // 12 hex digits, or "unknown" outside a git checkout
extern const bool kGitDirty;            // tracked files modified at build time
}  // namespace behave
