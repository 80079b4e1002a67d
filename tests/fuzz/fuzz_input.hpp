// The fuzzers' input as a file: kerb's loaders take paths, so each input is written to an anonymous
// in-memory file (memfd) and handed over as /proc/self/fd/N.
#pragma once

#include <sys/mman.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <string>

namespace kerb::fuzz {

/// An in-memory file holding one fuzzer input; closed when it goes out of scope.
class InputFile {
 public:
  InputFile(const std::uint8_t* data, std::size_t size) : fd_(memfd_create("kerb-fuzz", 0)) {
    if (fd_ < 0) return;
    std::size_t written = 0;
    while (written < size) {
      const ssize_t n = write(fd_, data + written, size - written);
      if (n <= 0) break;
      written += static_cast<std::size_t>(n);
    }
    lseek(fd_, 0, SEEK_SET);
  }
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;
  ~InputFile() {
    if (fd_ >= 0) close(fd_);
  }
  /// Whether the file exists (memfd_create may fail).
  bool ok() const { return fd_ >= 0; }
  /// Its path, readable by any loader.
  std::string path() const { return "/proc/self/fd/" + std::to_string(fd_); }

 private:
  int fd_;
};

}  // namespace kerb::fuzz
