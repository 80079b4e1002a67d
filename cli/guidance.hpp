// What the command line tells a newcomer: help wrapped to a readable width, the closest verb or
// option to a misspelt one, and usage errors that name every unknown option first.
#pragma once

#include <CLI/CLI.hpp>
#include <cstddef>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

namespace kerb::cli {

/// Width of the help texts, in columns.
inline constexpr std::size_t kHelpWidth = 80;

/// Edit distance of `a` and `b`: insertions, deletions, substitutions and swaps of two neighbours.
std::size_t edit_distance(std::string_view a, std::string_view b);

/// The candidate nearest to `word` by edit_distance() when it is near enough to be a typo of it
/// (at most 2 edits and at most half the word), the first of a tie; empty when none is.
std::string closest_match(std::string_view word, const std::vector<std::string>& candidates);

/// `text` wrapped at spaces to lines of at most `width` columns (a longer word keeps its own line).
/// Line breaks are kept; lines that start with two spaces (commands to copy) are kept whole.
std::string wrap_text(std::string_view text, std::size_t width);

/// CLI11's help layout wrapped to kHelpWidth: each option's type on the left, and on the right its
/// description followed by its choices or range, its default and what it excludes.
class HelpFormatter : public CLI::Formatter {
 public:
  HelpFormatter();
  /// The option's type (a validator's one-word type such as PATH in place of TEXT), "..." when it
  /// repeats, REQUIRED.
  std::string make_option_opts(const CLI::Option* option) const override;
  /// The description, then "One of: ..." (unless it names every choice) or "From A to B.", the
  /// default and the options it excludes, wrapped to the right column.
  std::string make_option_desc(const CLI::Option* option) const override;
  /// A verb in the list of verbs: its name in a narrow column, its description wrapped beside it.
  std::string make_subcommand(const CLI::App* verb) const override;
  /// The description at the top of a help page, wrapped.
  std::string make_description(const CLI::App* app) const override;
  /// The footer at the bottom of a help page, wrapped (commands kept whole).
  std::string make_footer(const CLI::App* app) const override;
};

/// Reports a usage error of `app` (parsed, or thrown out of parse) on `out` and returns the exit
/// code, 2: an unknown verb with the closest verb; else every unknown option of the verb, each with
/// the closest option, and stray arguments, before the error itself (say, a missing required
/// option); then where to read the options. `program` is the command as typed (argv[0]).
int report_usage_error(const CLI::App& app, const CLI::ParseError& error, const std::string& program,
                       std::ostream& out);

/// Reports `kerb help WORD` for a WORD that is no verb, as report_usage_error() an unknown verb.
int report_unknown_verb(const CLI::App& app, const std::string& word, const std::string& program,
                        std::ostream& out);

}  // namespace kerb::cli
