// The app's keys and the list of every key (see keys.hpp).
#include "keys.hpp"

#include <fmt/format.h>

#include <utility>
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
