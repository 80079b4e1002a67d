// Configuration: TOML preset files plus `--set key=value` overrides, read into plain structs.
// Every key read is marked; a key nobody read is an error (a typo never passes silently).
#pragma once

#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace kerb::sim {

/// Bad configuration: the message names the file (or --set), the key and the reason.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A flat view of a TOML document: dotted keys ("env.speed_kmh") to scalar values.
class Config {
 public:
  /// A scalar value of a key.
  using Value = std::variant<bool, std::int64_t, double, std::string>;

  /// An empty configuration (every getter returns its default).
  Config() = default;

  /// Parses a TOML file; throws ConfigError with the file, line and reason on a syntax error.
  static Config load(const std::string& path);

  /// Parses TOML text; `source` names it in errors and relative paths resolve against `base_dir`.
  static Config parse(std::string_view text, const std::string& source, const std::string& base_dir);

  /// Applies one `key=value` override (the value in TOML syntax; a bare word is taken as a string).
  /// Throws ConfigError when it is not of the form key=value.
  void set_override(const std::string& assignment);

  /// A real number in [lo, hi] (integers accepted). Throws ConfigError naming the key otherwise.
  double get_double(const std::string& key, double fallback, double lo, double hi);
  /// An integer in [lo, hi]. Throws ConfigError naming the key otherwise.
  std::int64_t get_int(const std::string& key, std::int64_t fallback, std::int64_t lo, std::int64_t hi);
  /// A boolean.
  bool get_bool(const std::string& key, bool fallback);
  /// A string; when `choices` is not empty it must be one of them.
  std::string get_string(const std::string& key, const std::string& fallback,
                         const std::vector<std::string>& choices = {});
  /// A file path; relative paths are resolved against the directory of the file that set them
  /// (the working directory for --set and for the fallback).
  std::string get_path(const std::string& key, const std::string& fallback);

  /// True when the key was given (in the file or by an override), not just defaulted by a getter.
  bool has(const std::string& key) const {
    const auto it = entries_.find(key);
    return it != entries_.end() && it->second.origin != "<default>";
  }

  /// The keys read but not given: each took its getter's fallback (the key's default), sorted.
  std::vector<std::string> defaulted_keys() const;

  /// The value of a key given or read; nullptr when there is none.
  const Value* value(const std::string& key) const {
    const auto it = entries_.find(key);
    return it == entries_.end() ? nullptr : &it->second.value;
  }

  /// The given keys (in the file or by an override) that start with `prefix`, sorted.
  std::vector<std::string> keys_with_prefix(const std::string& prefix) const;

  /// Throws ConfigError naming every key that was given but never read (unknown or misspelt keys).
  void check_all_used() const;

  /// Records the comment to_toml() writes beside a key already read (its declaration's doc line;
  /// see KeyTable).
  void annotate(const std::string& key, std::string comment);

  /// Every key given or read (a getter's fallback is recorded when the key is absent), with its value,
  /// in TOML syntax, sorted by key, each with its declaration's comment: the fully resolved
  /// configuration, for the run's record.
  std::string to_toml() const;

  /// A value in TOML syntax (strings quoted and escaped).
  static std::string toml_text(const Value& value);

  /// Name of the main source (file path, or "<defaults>").
  const std::string& source() const { return source_; }

 private:
  struct Entry {
    Value value;
    std::string origin;    // file path or "--set"
    std::string base_dir;  // for relative paths
    bool used = false;
    std::string comment{};  // written beside the value by to_toml()
  };
  Entry* find(const std::string& key);
  void remember_default(const std::string& key, Value value);  // records a getter's fallback
  [[noreturn]] void fail(const std::string& key, const Entry& entry, const std::string& reason) const;

  std::map<std::string, Entry> entries_;
  std::string source_ = "<defaults>";
};

/// The directory of kerb's shipped assets: $KERB_ASSETS if set, else the source tree's the build recorded,
/// else (that tree gone) the installed copy, <prefix>/share/kerb/assets.
std::string assets_dir();

}  // namespace kerb::sim
