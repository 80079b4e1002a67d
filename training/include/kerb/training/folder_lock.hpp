// One process per run folder: an advisory lock (flock) on DIR/.kerb.lock, held while the folder is
// written. The kernel drops it when the process ends, however it ends, so a lock left by a killed
// process never blocks the next one.
#pragma once

#include <filesystem>
#include <string>

namespace kerb::training {

/// Holds DIR/.kerb.lock (creating DIR) until destroyed. Throws std::runtime_error naming the folder
/// and the holder's pid and command when another process (or another lock in this one) holds it.
class FolderLock {
 public:
  /// `what` names the holder in the lock file and in the message of the process that is refused.
  FolderLock(const std::filesystem::path& dir, const std::string& what);
  /// Releases the lock.
  ~FolderLock();
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace kerb::training
