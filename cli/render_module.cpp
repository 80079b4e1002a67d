// Opens kerb's render module (render_module.hpp) on first use.
#include "render_module.hpp"

#include <dlfcn.h>
#include <fmt/format.h>

#include <filesystem>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

namespace kerb::cli {

namespace fs = std::filesystem;

namespace {

// Where the module may be, in order: beside the executable (the build folder), then the installed
// tree's library folder relative to its bin folder (KERB_RENDER_MODULE_FROM_BIN, from the build).
std::vector<fs::path> module_candidates() {
  std::error_code error;
  const fs::path exe = fs::read_symlink("/proc/self/exe", error);
  if (error) return {fs::path(kRenderModuleFile)};
  const fs::path bin = exe.parent_path();
  return {bin / kRenderModuleFile, (bin / KERB_RENDER_MODULE_FROM_BIN / kRenderModuleFile).lexically_normal()};
}

const RenderModule* open_module() {
  std::string reasons;
  for (const fs::path& candidate : module_candidates()) {
    std::error_code error;
    if (!fs::exists(candidate, error)) {
      reasons += fmt::format("\n  {}: no such file", candidate.string());
      continue;
    }
    void* handle = ::dlopen(candidate.c_str(), RTLD_NOW | RTLD_LOCAL);  // kept open until the process ends
    if (handle == nullptr) {
      const char* why = ::dlerror();
      reasons += fmt::format("\n  {}: {}", candidate.string(), why ? why : "cannot be opened");
      continue;
    }
    using Entry = const RenderModule* (*)();
    const auto entry = reinterpret_cast<Entry>(::dlsym(handle, "kerb_render_module"));
    if (entry == nullptr) {
      reasons += fmt::format("\n  {}: not kerb's render module (no kerb_render_module)", candidate.string());
      continue;
    }
    return entry();
  }
  throw std::runtime_error(fmt::format(
      "cannot load kerb's renderer {} (it is built beside the kerb executable and installed with it):{}",
      kRenderModuleFile, reasons));
}

}  // namespace

const RenderModule& render_module() {
  static std::once_flag once;
  static const RenderModule* module = nullptr;
  std::call_once(once, [] { module = open_module(); });  // a failure leaves `once` unset: the next call retries
  return *module;
}

}  // namespace kerb::cli
