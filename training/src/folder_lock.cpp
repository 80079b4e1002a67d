#include "kerb/training/folder_lock.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace kerb::training {

namespace fs = std::filesystem;

FolderLock::FolderLock(const fs::path& dir, const std::string& what) {
  fs::create_directories(dir);
  const fs::path file = dir / ".kerb.lock";
  fd_ = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    throw std::runtime_error(
        fmt::format("folder '{}': cannot open its lock '{}' ({})", dir.string(), file.string(), std::strerror(errno)));
  }
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    char holder[256] = {};
    const ssize_t n = ::pread(fd_, holder, sizeof holder - 1, 0);
    ::close(fd_);
    fd_ = -1;
    std::string who = n > 0 ? std::string(holder, static_cast<std::size_t>(n)) : std::string("unknown");
    while (!who.empty() && (who.back() == '\n' || who.back() == ' ')) who.pop_back();
    if (error == EWOULDBLOCK) {
      throw std::runtime_error(fmt::format(
          "folder '{}' is in use by another kerb process ({}); wait for it to end or stop it", dir.string(), who));
    }
    throw std::runtime_error(fmt::format("folder '{}': cannot lock '{}' ({})", dir.string(), file.string(),
                                         std::strerror(error)));
  }
  // The holder, for the message of a process that is refused.
  const std::string text = fmt::format("pid {}, {}\n", ::getpid(), what);
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, text.data(), text.size(), 0) < 0) {
    // The lock holds without the text; only the message of a refused process is poorer.
  }
}

FolderLock::~FolderLock() {
  if (fd_ >= 0) ::close(fd_);  // closing the descriptor releases the lock
}

}  // namespace kerb::training
