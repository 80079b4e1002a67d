#include "kerb/sim/config.hpp"

#include "kerb/sim/keys.hpp"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace kerb::sim {
namespace {

std::string describe(const Config::Value& v) {
  struct Visitor {
    std::string operator()(bool b) const { return b ? "true" : "false"; }
    std::string operator()(std::int64_t i) const { return std::to_string(i); }
    std::string operator()(double d) const {  // always a TOML float: "1.0", not the integer "1"
      std::string text = fmt::format("{}", d);
      if (text.find_first_of(".eni") == std::string::npos) text += ".0";
      return text;
    }
    std::string operator()(const std::string& s) const {
      std::string quoted = "\"";
      for (char c : s) {
        if (c == '"' || c == '\\') quoted += '\\';
        quoted += c;
      }
      return quoted + "\"";
    }
  };
  return std::visit(Visitor{}, v);
}

// Converts one TOML leaf to a Value; false when the node is not a supported scalar.
bool to_value(const toml::node& node, Config::Value& out) {
  if (auto b = node.value_exact<bool>()) {
    out = *b;
  } else if (auto i = node.value_exact<std::int64_t>()) {
    out = *i;
  } else if (auto d = node.value_exact<double>()) {
    out = *d;
  } else if (auto s = node.value_exact<std::string>()) {
    out = *s;
  } else {
    return false;
  }
  return true;
}

}  // namespace

Config Config::load(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw ConfigError(fmt::format("config file '{}': cannot open: no such file", path));
  }
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw ConfigError(fmt::format("config file '{}': cannot open: not a regular file", path));
  }
  std::ifstream in(path);
  if (!in) throw ConfigError(fmt::format("config file '{}': cannot open for reading", path));
  std::stringstream text;
  text << in.rdbuf();
  const std::string dir = std::filesystem::absolute(std::filesystem::path(path)).parent_path().string();
  return parse(text.str(), path, dir);
}

Config Config::parse(std::string_view text, const std::string& source, const std::string& base_dir) {
  Config config;
  config.source_ = source;
  toml::table table;
  try {
    table = toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    throw ConfigError(fmt::format("config file '{}', line {}, column {}: {}", source, e.source().begin.line,
                                  e.source().begin.column, e.description()));
  }
  // Flatten nested tables into dotted keys.
  std::vector<std::pair<std::string, const toml::table*>> stack{{"", &table}};
  while (!stack.empty()) {
    auto [prefix, tbl] = stack.back();
    stack.pop_back();
    for (auto&& [k, node] : *tbl) {
      const std::string key = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
      if (const auto* sub = node.as_table()) {
        stack.emplace_back(key, sub);
        continue;
      }
      Value value;
      if (!to_value(node, value)) {
        throw ConfigError(
            fmt::format("config file '{}', line {}: key '{}': only numbers, booleans and strings are "
                        "supported here",
                        source, node.source().begin.line, key));
      }
      config.entries_[key] = Entry{std::move(value), source, base_dir, false};
    }
  }
  return config;
}

void Config::set_override(const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw ConfigError(fmt::format("--set '{}': expected key=value, e.g. env.speed_kmh=60", assignment));
  }
  std::string key = assignment.substr(0, eq);
  const std::string text = assignment.substr(eq + 1);
  while (!key.empty() && key.back() == ' ') key.pop_back();
  Value value = text;  // a bare word is a string
  try {
    const toml::table parsed = toml::parse("v = " + text);
    if (const auto* node = parsed.get("v")) {
      Value typed;
      if (to_value(*node, typed)) value = typed;
    }
  } catch (const toml::parse_error&) {
    // not a TOML literal: keep it as a plain string
  }
  const std::string cwd = std::filesystem::current_path().string();
  entries_[key] = Entry{std::move(value), "--set", cwd, false};
}

Config::Entry* Config::find(const std::string& key) {
  auto it = entries_.find(key);
  if (it == entries_.end()) return nullptr;
  it->second.used = true;
  return &it->second;
}

void Config::fail(const std::string& key, const Entry& entry, const std::string& reason) const {
  if (entry.origin == "--set") throw ConfigError(fmt::format("--set {}: {}", key, reason));
  throw ConfigError(fmt::format("config file '{}': key '{}': {}", entry.origin, key, reason));
}

void Config::remember_default(const std::string& key, Value value) {
  entries_[key] = Entry{std::move(value), "<default>", "", true};
}

double Config::get_double(const std::string& key, double fallback, double lo, double hi) {
  const Entry* e = find(key);
  if (!e) {
    remember_default(key, fallback);
    return fallback;
  }
  double v = 0.0;
  if (const auto* d = std::get_if<double>(&e->value)) {
    v = *d;
  } else if (const auto* i = std::get_if<std::int64_t>(&e->value)) {
    v = static_cast<double>(*i);
  } else {
    fail(key, *e, fmt::format("expected a number, got {}", describe(e->value)));
  }
  if (!std::isfinite(v)) fail(key, *e, fmt::format("must be finite, got {}", v));
  if (v < lo || v > hi) fail(key, *e, fmt::format("{} is out of range [{}, {}]", v, lo, hi));
  return v;
}

std::int64_t Config::get_int(const std::string& key, std::int64_t fallback, std::int64_t lo,
                             std::int64_t hi) {
  const Entry* e = find(key);
  if (!e) {
    remember_default(key, fallback);
    return fallback;
  }
  const auto* i = std::get_if<std::int64_t>(&e->value);
  if (!i) fail(key, *e, fmt::format("expected an integer, got {}", describe(e->value)));
  if (*i < lo || *i > hi) fail(key, *e, fmt::format("{} is out of range [{}, {}]", *i, lo, hi));
  return *i;
}

bool Config::get_bool(const std::string& key, bool fallback) {
  const Entry* e = find(key);
  if (!e) {
    remember_default(key, fallback);
    return fallback;
  }
  const auto* b = std::get_if<bool>(&e->value);
  if (!b) fail(key, *e, fmt::format("expected true or false, got {}", describe(e->value)));
  return *b;
}

std::string Config::get_string(const std::string& key, const std::string& fallback,
                               const std::vector<std::string>& choices) {
  const Entry* e = find(key);
  if (!e) {
    remember_default(key, fallback);
    return fallback;
  }
  const auto* s = std::get_if<std::string>(&e->value);
  if (!s) fail(key, *e, fmt::format("expected a string, got {}", describe(e->value)));
  if (!choices.empty()) {
    bool ok = false;
    for (const auto& c : choices) ok = ok || c == *s;
    if (!ok) fail(key, *e, fmt::format("'{}' is not one of: {}", *s, fmt::join(choices, ", ")));
  }
  return *s;
}

std::string Config::get_path(const std::string& key, const std::string& fallback) {
  Entry* e = find(key);
  if (!e) {
    remember_default(key, fallback);
    return fallback;
  }
  const auto* s = std::get_if<std::string>(&e->value);
  if (!s) fail(key, *e, fmt::format("expected a path string, got {}", describe(e->value)));
  if (s->empty()) fail(key, *e, "the path is empty");
  std::filesystem::path p(*s);
  if (p.is_relative()) p = std::filesystem::path(e->base_dir) / p;
  const std::string resolved = p.lexically_normal().string();
  e->value = resolved;  // the run's record (to_toml) names the file itself, wherever it is read from
  return resolved;
}

std::vector<std::string> Config::keys_with_prefix(const std::string& prefix) const {
  std::vector<std::string> out;
  for (const auto& [key, entry] : entries_)
    if (entry.origin != "<default>" && key.compare(0, prefix.size(), prefix) == 0) out.push_back(key);
  return out;
}

std::vector<std::string> Config::defaulted_keys() const {
  std::vector<std::string> out;
  for (const auto& [key, entry] : entries_)
    if (entry.origin == "<default>") out.push_back(key);
  return out;
}

void Config::check_all_used() const {
  std::vector<std::string> unknown;
  for (const auto& [key, e] : entries_) {
    if (!e.used) {
      unknown.push_back(e.origin == "--set" ? fmt::format("--set {}", key)
                                            : fmt::format("config file '{}': key '{}'", e.origin, key));
    }
  }
  if (!unknown.empty()) {
    throw ConfigError(fmt::format("unknown configuration key{}: {} (misspelt, or not used by this command)",
                                  unknown.size() > 1 ? "s" : "", fmt::join(unknown, "; ")));
  }
}

void Config::annotate(const std::string& key, std::string comment) {
  const auto it = entries_.find(key);
  if (it != entries_.end()) it->second.comment = std::move(comment);
}

std::string Config::to_toml() const {
  std::string out;
  for (const auto& [key, e] : entries_) {
    const std::string line = fmt::format("{} = {}", key, describe(e.value));
    out += e.comment.empty() ? line + "\n" : fmt::format("{:<40} # {}\n", line, e.comment);
  }
  return out;
}

std::string Config::toml_text(const Value& value) {
  return describe(value);
}

std::string range_text(double lo, double hi) {
  // 1e+09 rather than 1000000000: the bounds' magnitude at a glance.
  auto bound = [](double v) { return std::abs(v) >= 1e6 ? fmt::format("{:g}", v) : fmt::format("{}", v); };
  return fmt::format("[{}, {}]", bound(lo), bound(hi));
}

std::string range_text(std::int64_t lo, std::int64_t hi) {
  return fmt::format("[{}, {}]", lo, hi);
}

std::string key_comment(const std::string& doc, const std::string& unit) {
  return unit.empty() ? doc : fmt::format("{} ({})", doc, unit);
}

std::string assets_dir() {
  if (const char* env = std::getenv("KERB_ASSETS"); env && *env) return env;
  // The source tree's assets while it exists, else those `cmake --install` copied.
  std::error_code error;
  if (std::filesystem::is_directory(KERB_ASSETS_DIR, error)) return KERB_ASSETS_DIR;
  return KERB_INSTALLED_ASSETS_DIR;
}

}  // namespace kerb::sim
