// The app's keys and the list of every key (see keys.hpp).
#include "keys.hpp"

#include <fmt/format.h>

#include <filesystem>
#include <utility>
#include <variant>
#include <vector>

#include "kerb/algorithms/cpo.hpp"
#include "kerb/algorithms/lagrangian.hpp"
#include "kerb/algorithms/ppo.hpp"
#include "kerb/algorithms/trainer.hpp"
#include "kerb/sim/intersection.hpp"
#include "kerb/sim/lane_keeping.hpp"
#include "tasks.hpp"

namespace kerb::cli {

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

namespace {

// A Markdown table cell: the text with its pipes escaped, "–" when empty.
std::string cell(const std::string& text) {
  std::string out;
  for (char c : text) out += c == '|' ? std::string("\\|") : std::string(1, c);
  return out.empty() ? std::string("–") : out;
}

// A cell set in code type (backticks).
std::string code(const std::string& text) {
  return text.empty() ? cell(text) : fmt::format("`{}`", cell(text));
}

std::string table(const std::string& title, const std::string& note, const std::vector<sim::KeyDoc>& keys) {
  std::string out = fmt::format("## {}\n\n", title);
  if (!note.empty()) out += note + "\n\n";
  out += "| key | default | values | unit | what it sets |\n|---|---|---|---|---|\n";
  for (const sim::KeyDoc& k : keys)
    out += fmt::format("| {} | {} | {} | {} | {} |\n", code(k.name), code(k.default_toml), cell(k.range), cell(k.unit),
                       cell(k.doc));
  return out + "\n";
}

template <class... Docs>
std::vector<sim::KeyDoc> joined(Docs... docs) {
  std::vector<sim::KeyDoc> out;
  for (const auto& d : {docs...}) out.insert(out.end(), d.begin(), d.end());
  return out;
}

}  // namespace

std::string keys_markdown() {
  std::string out =
      "# Configuration keys\n\n"
      "Every key a preset may set (or `--set KEY=VALUE` override), as `kerb keys` prints it; this page is that\n"
      "output. The default is the value with no preset; the shipped presets (`assets/presets/`) set most\n"
      "keys, with a comment on each that says where it differs from the paper. A value outside its range, a\n"
      "key of the wrong type and a key no command reads are errors that name the file and the key. A run's\n"
      "`config.toml` holds every key it read, each with its value and the line below as a comment.\n\n";
  out += table("Every preset", "", joined(task_keys().docs(), schema_keys().docs()));
  out += table("Lane keeping: the task", "", joined(sim::lane_keeping_keys().docs(), sim::road_keys().docs()));
  out += table("Lane keeping: the vehicle", "The bicycle model's parameters (the Bullet car is built from them too).",
               sim::vehicle_keys().docs());
  out += table("Lane keeping: the Bullet world", "Read only with `env.dynamics = \"bullet\"`.", sim::bullet_keys().docs());
  out += table("Lane keeping: the baseline controller", "", sim::lane_keeping_baseline_keys().docs());
  out += table("The intersection: the task", "",
               joined(sim::intersection_keys().docs(), sim::layout_keys().docs()));
  out += table("The intersection: the reservation planner", "", sim::intersection_baseline_keys().docs());
  std::vector<sim::KeyDoc> training = joined(algorithms::trainer_keys().docs(), checkpoint_keys().docs());
  training.push_back(algorithms::further_risk_limit_doc());
  out += table("Training: the learners, the networks, the critics", "", training);
  out += table("PPO (`--algo ppo`, `ppo-lag`, `pid-lag`)", "", algorithms::ppo_keys().docs());
  out += table("CPO, Parallel CPO, TRPO (`--algo cpo`, `pcpo`, `trpo`, `trpo-lag`)", "",
               joined(algorithms::cpo_keys().docs(), algorithms::pcpo_keys().docs()));
  out += table("Lagrangian multipliers (`--algo ppo-lag`, `trpo-lag`)", "", algorithms::lagrangian_keys().docs());
  out += table("The PID multiplier (`--algo pid-lag`)", "", algorithms::pid_keys().docs());
  return out;
}

}  // namespace kerb::cli
