// One kerb process per output folder: an advisory lock (flock) on DIR/.kerb.lock, held for the
// process's lifetime. The kernel drops it when the process ends, however it ends, so a lock left by
// a killed process never blocks the next one.
#pragma once

#include <filesystem>
#include <string>

namespace kerb::cli {

/// Holds DIR/.kerb.lock (creating DIR) until destroyed. Throws std::runtime_error naming the folder
/// and the holder's pid and command when another process holds it.
class FolderLock {
 public:
  /// `what` names the holder in the lock file and in the message of the process that is refused.
  FolderLock(const std::filesystem::path& dir, const std::string& what);
  ~FolderLock();
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace kerb::cli
