// The build's facts (compile definitions of this file, training/CMakeLists.txt).
#include "git_commit.hpp"  // KERB_GIT_COMMIT, generated at build time
#include "kerb/training/run.hpp"

namespace kerb::training {

const BuildInfo& build_info() {
  static const BuildInfo info{KERB_VERSION, KERB_GIT_COMMIT, KERB_COMPILER, KERB_BUILD_TYPE, KERB_CXX_FLAGS};
  return info;
}

}  // namespace kerb::training
