// Configuration keys declared once. A KeyTable binds each key of a settings struct to its member
// (whose initializer is the default) with the key's bounds, unit and one doc line; the loader
// (read), the check of a struct built in code (check), the run's config.toml (the doc line beside
// each value) and `kerb keys` (docs/config.md) all read that one declaration.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "kerb/sim/config.hpp"

namespace kerb::sim {

/// What a key's declaration says, for documentation (`kerb keys`, docs/config.md).
struct KeyDoc {
  std::string name;          ///< dotted key, e.g. "ppo.clip"
  std::string default_toml;  ///< the default (a default-constructed struct's value), in TOML syntax
  std::string range;         ///< the values it takes, e.g. "[1e-06, 0.999]" or "\"slip\", \"stock\""
  std::string unit;          ///< the unit of its value; empty when it has none
  std::string doc;           ///< one line: what it sets (and the paper's value where it gives one)
};

/// "[lo, hi]" with the shortest round-trip form of each bound.
std::string range_text(double lo, double hi);
/// "[lo, hi]" of integer bounds.
std::string range_text(std::int64_t lo, std::int64_t hi);
/// The comment config.toml writes beside a key: its doc line, and its unit in parentheses.
std::string key_comment(const std::string& doc, const std::string& unit);

/// The keys of one settings struct S. read() fills an S from a Config (each absent key keeps the
/// member's value), check() applies the same bounds to an S built in code and throws (by default
/// std::invalid_argument) naming the key, docs() lists the declarations.
template <class S>
class KeyTable {
 public:
  /// A real key in [lo, hi] stored as is.
  KeyTable& real(std::string name, double S::*member, double lo, double hi, std::string unit, std::string doc) {
    return real(
        std::move(name), [member](const S& s) { return s.*member; }, [member](S& s, double v) { s.*member = v; }, lo,
        hi, std::move(unit), std::move(doc));
  }
  /// A real key in [lo, hi] read and written through accessors (a nested member, a converted unit).
  template <class Get, class Set>
  KeyTable& real(std::string name, Get get, Set set, double lo, double hi, std::string unit, std::string doc) {
    const std::string key = name;
    entries_.push_back(Entry{
        [key, get, set, lo, hi, comment = key_comment(doc, unit)](Config& cfg, S& s) {
          set(s, cfg.get_double(key, get(s), lo, hi));
          cfg.annotate(key, comment);
        },
        [key, get, lo, hi](const S& s) {
          const double v = get(s);
          return v >= lo && v <= hi ? std::string()  // NaN fails too
                                    : key + " must be in " + range_text(lo, hi) + ", got " + Config::toml_text(v);
        },
        [key, get, lo, hi, unit, doc](const S& s) {
          return std::vector<KeyDoc>{{key, Config::toml_text(get(s)), range_text(lo, hi), unit, doc}};
        }});
    return *this;
  }
  /// An integer key in [lo, hi] (an int or std::int64_t member).
  template <class I>
  KeyTable& integer(std::string name, I S::*member, std::int64_t lo, std::int64_t hi, std::string unit,
                    std::string doc) {
    return integer(
        std::move(name), [member](const S& s) { return static_cast<std::int64_t>(s.*member); },
        [member](S& s, std::int64_t v) { s.*member = static_cast<I>(v); }, lo, hi, std::move(unit), std::move(doc));
  }
  /// An integer key in [lo, hi] read and written through accessors.
  template <class Get, class Set>
  KeyTable& integer(std::string name, Get get, Set set, std::int64_t lo, std::int64_t hi, std::string unit,
                    std::string doc) {
    const std::string key = name;
    entries_.push_back(Entry{
        [key, get, set, lo, hi, comment = key_comment(doc, unit)](Config& cfg, S& s) {
          set(s, cfg.get_int(key, get(s), lo, hi));
          cfg.annotate(key, comment);
        },
        [key, get, lo, hi](const S& s) {
          const std::int64_t v = get(s);
          return v >= lo && v <= hi ? std::string()
                                    : key + " must be in " + range_text(lo, hi) + ", got " + std::to_string(v);
        },
        [key, get, lo, hi, unit, doc](const S& s) {
          return std::vector<KeyDoc>{{key, std::to_string(get(s)), range_text(lo, hi), unit, doc}};
        }});
    return *this;
  }
  /// A boolean key.
  KeyTable& flag(std::string name, bool S::*member, std::string doc) {
    const std::string key = name;
    entries_.push_back(Entry{
        [key, member, comment = key_comment(doc, "")](Config& cfg, S& s) {
          s.*member = cfg.get_bool(key, s.*member);
          cfg.annotate(key, comment);
        },
        [](const S&) { return std::string(); },
        [key, member, doc](const S& s) { return std::vector<KeyDoc>{{key, s.*member ? "true" : "false", "true, false", "", doc}}; }});
    return *this;
  }
  /// A string key naming one of the values of E (a member of type E).
  template <class E>
  KeyTable& choice(std::string name, E S::*member, std::vector<std::pair<std::string, E>> names, std::string doc) {
    return choice(
        std::move(name), [member](const S& s) { return s.*member; }, [member](S& s, E v) { s.*member = v; },
        std::move(names), std::move(doc));
  }
  /// A string key naming one of the values of E, read and written through accessors.
  template <class E, class Get, class Set>
  KeyTable& choice(std::string name, Get get, Set set, std::vector<std::pair<std::string, E>> names,
                   std::string doc) {
    const std::string key = name;
    std::vector<std::string> words;
    std::string range;
    for (const auto& [word, value] : names) {
      words.push_back(word);
      range += (range.empty() ? "" : ", ") + Config::toml_text(word);
    }
    auto word_of = [names](E value) {
      for (const auto& [word, v] : names)
        if (v == value) return word;
      return std::string("?");
    };
    entries_.push_back(Entry{
        [key, get, set, names, words, word_of, comment = key_comment(doc, "")](Config& cfg, S& s) {
          const std::string word = cfg.get_string(key, word_of(get(s)), words);
          for (const auto& [w, v] : names)
            if (w == word) set(s, v);
          cfg.annotate(key, comment);
        },
        [](const S&) { return std::string(); },
        [key, get, word_of, range, doc](const S& s) {
          return std::vector<KeyDoc>{{key, Config::toml_text(word_of(get(s))), range, "", doc}};
        }});
    return *this;
  }
  /// A file path (relative paths resolve against the file that set them); the member's value is the
  /// default, shown in the docs as `shown_default`.
  KeyTable& path(std::string name, std::string S::*member, std::string shown_default, std::string doc) {
    const std::string key = name;
    entries_.push_back(Entry{
        [key, member, comment = key_comment(doc, "")](Config& cfg, S& s) {
          s.*member = cfg.get_path(key, s.*member);
          cfg.annotate(key, comment);
        },
        [](const S&) { return std::string(); },
        [key, shown_default, doc](const S&) {
          return std::vector<KeyDoc>{{key, Config::toml_text(shown_default), "a file path", "", doc}};
        }});
    return *this;
  }
  /// The keys of a member struct M, declared by its own table.
  template <class M>
  KeyTable& part(M S::*member, const KeyTable<M>& keys) {
    entries_.push_back(Entry{[member, &keys](Config& cfg, S& s) { keys.read(cfg, s.*member); },
                             [member, &keys](const S& s) { return keys.first_error(s.*member); },
                             [member, &keys](const S& s) { return keys.docs(s.*member); }});
    return *this;
  }

  /// Fills s from cfg, every key in declaration order; throws ConfigError naming the key.
  void read(Config& cfg, S& s) const {
    for (const Entry& e : entries_) e.read(cfg, s);
  }
  /// Applies every key's bounds to s; throws Error naming the first key out of them.
  template <class Error = std::invalid_argument>
  void check(const S& s) const {
    if (std::string why = first_error(s); !why.empty()) throw Error(why);
  }
  /// "KEY must be in [lo, hi], got V" for the first key of s out of its bounds; empty when none is.
  std::string first_error(const S& s) const {
    for (const Entry& e : entries_)
      if (std::string why = e.check(s); !why.empty()) return why;
    return {};
  }
  /// The declarations, defaults taken from `defaults`.
  std::vector<KeyDoc> docs(const S& defaults = S{}) const {
    std::vector<KeyDoc> out;
    for (const Entry& e : entries_) {
      std::vector<KeyDoc> docs = e.doc(defaults);
      out.insert(out.end(), docs.begin(), docs.end());
    }
    return out;
  }

 private:
  struct Entry {
    std::function<void(Config&, S&)> read;
    std::function<std::string(const S&)> check;  // the reason s is out of bounds; empty if it is not
    std::function<std::vector<KeyDoc>(const S&)> doc;  // one declaration, or a part's
  };
  std::vector<Entry> entries_;
};

}  // namespace kerb::sim
