#include "guidance.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <sstream>

namespace kerb::cli {
namespace {

// Width of the verbs' name column in the list of verbs ("  validate" and a space).
constexpr std::size_t kVerbColumn = 12;

// Whether a left-over argument was meant as an option: a dash and a letter or a second dash ("-5" is
// a negative number, a value).
bool looks_like_option(std::string_view arg) {
  return arg.size() > 1 && arg[0] == '-' &&
         (arg[1] == '-' || std::isalpha(static_cast<unsigned char>(arg[1])));
}

// "--seed=3" names the option "--seed".
std::string option_name(std::string_view arg) {
  return std::string(arg.substr(0, arg.find('=')));
}

// Every name the options of `app` answer to: "--seed", "-h", ...
std::vector<std::string> option_names(const CLI::App& app) {
  std::vector<std::string> names;
  for (const CLI::Option* option : app.get_options()) {
    for (const auto& name : option->get_lnames()) names.push_back("--" + name);
    for (const auto& name : option->get_snames()) names.push_back("-" + name);
  }
  return names;
}

std::vector<std::string> verb_names(const CLI::App& app) {
  std::vector<std::string> names;
  for (const CLI::App* verb : app.get_subcommands({})) names.push_back(verb->get_name());
  return names;
}

// ". Did you mean 'X'?" or nothing.
std::string did_you_mean(const std::string& suggestion) {
  return suggestion.empty() ? "" : fmt::format(" Did you mean '{}'?", suggestion);
}

// CLI11 appends each validator's description to the type name ("INT:INT in [1 - 10]",
// "TEXT:{a,b}", "TEXT:PATH"): the type, then the validators' parts.
std::vector<std::string> type_parts(const CLI::Option* option) {
  std::vector<std::string> parts;
  std::string rest = option->get_type_name();
  for (std::size_t colon; (colon = rest.find(':')) != std::string::npos; rest.erase(0, colon + 1))
    parts.push_back(rest.substr(0, colon));
  parts.push_back(rest);
  return parts;
}

// A validator's one-word type such as PATH (upper-case letters only).
bool is_type_word(const std::string& part) {
  return !part.empty() && std::all_of(part.begin(), part.end(), [](char c) { return c >= 'A' && c <= 'Z'; });
}

// "{a,b,c}" -> {"a", "b", "c"}; anything else -> {}.
std::vector<std::string> choices_of(const std::string& part) {
  if (part.size() < 2 || part.front() != '{' || part.back() != '}') return {};
  std::vector<std::string> choices;
  std::stringstream in(part.substr(1, part.size() - 2));
  for (std::string choice; std::getline(in, choice, ',');) choices.push_back(choice);
  return choices;
}

// "INT in [1 - 1000000]" -> "From 1 to 1000000."; anything else -> "".
std::string range_of(const std::string& part) {
  const std::size_t open = part.find(" in ["), dash = part.find(" - "), close = part.rfind(']');
  if (open == std::string::npos || dash == std::string::npos || close == std::string::npos || dash < open)
    return "";
  return fmt::format("From {} to {}.", part.substr(open + 5, dash - open - 5),
                     part.substr(dash + 3, close - dash - 3));
}

}  // namespace

std::size_t edit_distance(std::string_view a, std::string_view b) {
  // Optimal string alignment: Levenshtein's table plus a swap of two neighbouring characters at
  // the cost of one edit ("trian" is one edit from "train").
  std::vector<std::vector<std::size_t>> d(a.size() + 1, std::vector<std::size_t>(b.size() + 1));
  for (std::size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  }
  return d[a.size()][b.size()];
}

std::string closest_match(std::string_view word, const std::vector<std::string>& candidates) {
  // Dashes do not count towards the word's length: "--sed" is a word of 3.
  const std::size_t letters = word.size() - std::min(word.find_first_not_of('-'), word.size());
  const std::size_t limit = std::min<std::size_t>(2, letters / 2);
  std::string best;
  std::size_t best_distance = limit + 1;
  for (const auto& candidate : candidates) {
    const std::size_t distance = edit_distance(word, candidate);
    if (distance < best_distance) {
      best = candidate;
      best_distance = distance;
    }
  }
  return best;
}

std::string wrap_text(std::string_view text, std::size_t width) {
  std::string out;
  std::size_t start = 0;
  while (start <= text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = text.substr(start, end - start);
    if (line.substr(0, 2) == "  ") {
      out += line;
    } else {
      std::size_t column = 0;
      std::size_t word_start = line.find_first_not_of(' ');
      while (word_start != std::string_view::npos) {
        // A `quoted command` is one word: it is not broken.
        const std::size_t quote_end = line[word_start] == '`' ? line.find('`', word_start + 1) : word_start;
        std::size_t word_end = line.find(' ', quote_end == std::string_view::npos ? word_start : quote_end);
        if (word_end == std::string_view::npos) word_end = line.size();
        const std::string_view word = line.substr(word_start, word_end - word_start);
        if (column > 0 && column + 1 + word.size() > width) {
          out += '\n';
          column = 0;
        } else if (column > 0) {
          out += ' ';
          ++column;
        }
        out += word;
        column += word.size();
        word_start = line.find_first_not_of(' ', word_end);
      }
    }
    if (end == text.size()) break;
    out += '\n';
    start = end + 1;
  }
  return out;
}

HelpFormatter::HelpFormatter() {
  column_width(28);
  label("SUBCOMMAND", "VERB");
}

std::string HelpFormatter::make_option_opts(const CLI::Option* option) const {
  if (option->get_type_size() == 0) return "";  // a flag
  const std::vector<std::string> parts = type_parts(option);
  std::string type = parts.front();
  for (std::size_t k = 1; k < parts.size(); ++k)
    if (is_type_word(parts[k])) type = parts[k];
  std::string out = type.empty() ? "" : " " + type;
  if (option->get_expected_max() == CLI::detail::expected_max_vector_size) out += " ...";
  if (option->get_required()) out += " REQUIRED";
  return out;
}

std::string HelpFormatter::make_option_desc(const CLI::Option* option) const {
  std::string text = option->get_description();
  auto sentence = [&text](const std::string& more) {
    if (more.empty()) return;
    if (!text.empty()) text += text.back() == '.' ? " " : ". ";
    text += more;
  };
  const std::vector<std::string> parts = type_parts(option);
  for (std::size_t k = 1; k < parts.size(); ++k) {
    const std::vector<std::string> choices = choices_of(parts[k]);
    // Listed unless the description already names each choice (and says what it does).
    const bool named = std::all_of(choices.begin(), choices.end(),
                                   [&](const std::string& c) { return text.find(c) != std::string::npos; });
    if (!choices.empty() && !named) sentence("One of: " + CLI::detail::join(choices, ", ") + ".");
    sentence(range_of(parts[k]));
  }
  std::string fallback = option->get_default_str();
  if (fallback.size() > 1 && fallback.front() == '[' && fallback.back() == ']')  // a list's default
    fallback = fallback.substr(1, fallback.size() - 2);
  if (!fallback.empty()) sentence("Default: " + fallback + ".");
  std::vector<std::string> excluded;
  for (const CLI::Option* other : option->get_excludes()) excluded.push_back(other->get_name());
  if (!excluded.empty()) sentence("Not with " + CLI::detail::join(excluded, ", ") + ".");
  if (!text.empty() && text.back() != '.') text += '.';
  return wrap_text(text, kHelpWidth - get_column_width());
}

std::string HelpFormatter::make_subcommand(const CLI::App* verb) const {
  std::stringstream out;
  CLI::detail::format_help(out, verb->get_name(),
                           wrap_text(verb->get_description(), kHelpWidth - kVerbColumn), kVerbColumn);
  return out.str();
}

std::string HelpFormatter::make_description(const CLI::App* app) const {
  const std::string description = CLI::Formatter::make_description(app);
  return description.empty() ? description : wrap_text(description, kHelpWidth);
}

std::string HelpFormatter::make_footer(const CLI::App* app) const {
  return app->get_footer().empty() ? "" : wrap_text(app->get_footer(), kHelpWidth) + "\n";
}

int report_unknown_verb(const CLI::App& app, const std::string& word, const std::string& program,
                        std::ostream& out) {
  out << fmt::format("kerb: unknown command '{}'.{} Run `{} help` for the list.\n", word,
                     did_you_mean(closest_match(word, verb_names(app))), program);
  return 2;
}

int report_usage_error(const CLI::App& app, const CLI::ParseError& error, const std::string& program,
                       std::ostream& out) {
  const std::vector<CLI::App*> parsed = app.get_subcommands();
  const CLI::App* verb = parsed.empty() ? nullptr : parsed.front();
  // Before a verb: a word that should have been one.
  for (const std::string& arg : app.remaining())
    if (!looks_like_option(arg) && !verb) return report_unknown_verb(app, arg, program, out);

  // Every argument that CLI11 left over, before the error that stopped it: a misspelt option
  // explains a "required" error after it, or makes it moot.
  bool reported = false;
  auto report_left_over = [&](const CLI::App& where, const std::string& prefix) {
    const std::vector<std::string> names = option_names(where);
    bool after_unknown_option = false;  // a word right after an unknown option is taken for its value
    for (const std::string& arg : where.remaining()) {
      if (looks_like_option(arg)) {
        const std::string name = option_name(arg);
        out << fmt::format("{}: unknown option '{}'.{}\n", prefix, name,
                           did_you_mean(closest_match(name, names)));
        after_unknown_option = arg.find('=') == std::string::npos;
      } else if (!after_unknown_option) {
        out << fmt::format("{}: unexpected argument '{}'.\n", prefix, arg);
      } else {
        after_unknown_option = false;
      }
      reported = true;
    }
  };
  report_left_over(app, "kerb");
  const std::string prefix = verb ? "kerb " + verb->get_name() : "kerb";
  if (verb) report_left_over(*verb, prefix);
  // An ExtrasError is what was just reported; anything else is a further error.
  if (!reported || dynamic_cast<const CLI::ExtrasError*>(&error) == nullptr)
    out << fmt::format("{}: {}\n", prefix, error.what());
  if (verb)
    out << fmt::format("Run `{} help {}` for the options of kerb {}.\n", program, verb->get_name(),
                       verb->get_name());
  else
    out << fmt::format("Run `{} help` for the list of verbs.\n", program);
  return 2;
}

}  // namespace kerb::cli
