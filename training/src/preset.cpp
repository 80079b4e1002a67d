// A run's configuration: the preset, its overrides, and the note on defaults (see preset.hpp).
#include "kerb/training/preset.hpp"

#include <fmt/format.h>

#include <cstdint>
#include <filesystem>
#include <variant>

#include "kerb/tasks/task.hpp"

namespace kerb::training {

namespace {

// Two values equal as TOML values (an integer and a real of the same value are equal; a path
// relative to the preset's folder `base` equals the path it resolves to).
bool same_value(const sim::Config::Value& a, const sim::Config::Value& b, const std::filesystem::path& base) {
  auto number = [](const sim::Config::Value& v, double& out) {
    if (const auto* d = std::get_if<double>(&v)) return out = *d, true;
    if (const auto* i = std::get_if<std::int64_t>(&v)) return out = static_cast<double>(*i), true;
    return false;
  };
  double x = 0.0, y = 0.0;
  if (number(a, x) && number(b, y)) return x == y;
  const auto* path = std::get_if<std::string>(&b);
  if (path && std::holds_alternative<std::string>(a) && !path->empty() &&
      std::get<std::string>(a) == (base / *path).lexically_normal().string())
    return true;
  return a == b;
}

}  // namespace

sim::Config load_preset(const PresetOptions& o, const std::string& default_path) {
  std::string path = o.config_path;
  if (!path.empty() && !o.task.empty()) throw sim::ConfigError("give either --config or --task, not both");
  if (path.empty() && o.task.empty() && !default_path.empty()) path = default_path;
  if (path.empty())
    path = tasks::preset_path(o.task.empty() ? "lane_keeping" : o.task);
  sim::Config config = sim::Config::load(path);
  for (const auto& assignment : o.overrides) config.set_override(assignment);
  return config;
}

std::string defaults_note(const sim::Config& config, const std::string& task) {
  namespace fs = std::filesystem;
  const fs::path presets = fs::path(sim::assets_dir()) / "presets";
  std::error_code ec;
  const fs::path source = fs::weakly_canonical(config.source(), ec);
  if (!ec && source.parent_path() == fs::weakly_canonical(presets, ec)) return {};  // a shipped preset
  const fs::path shipped = presets / (task + ".toml");
  if (!fs::exists(shipped, ec)) return {};
  const sim::Config preset = sim::Config::load(shipped.string());
  std::vector<std::string> differ;
  for (const std::string& key : config.defaulted_keys()) {
    const sim::Config::Value* ours = config.value(key);
    const sim::Config::Value* theirs = preset.value(key);
    if (ours && theirs && !same_value(*ours, *theirs, shipped.parent_path()))
      differ.push_back(fmt::format("{} = {} (the preset: {})", key, sim::Config::toml_text(*ours),
                                   sim::Config::toml_text(*theirs)));
  }
  if (differ.empty()) return {};
  return fmt::format("note: {} key{} absent from '{}' take{} kerb's default{}, which the shipped {} preset ({}) sets "
                     "otherwise: {}; `kerb keys` lists every default",
                     differ.size(), differ.size() > 1 ? "s" : "", config.source(), differ.size() > 1 ? "" : "s",
                     differ.size() > 1 ? "s" : "", task, shipped.string(), fmt::join(differ, ", "));
}

}  // namespace kerb::training
