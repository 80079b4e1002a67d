// What the command line tells a newcomer: the closest verb or option, wrapped help, usage errors
// that name every unknown option before a missing required one.
#include "guidance.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <CLI/CLI.hpp>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

namespace kerb::cli {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// Every line of `text` fits in `width` columns.
void expect_lines_within(const std::string& text, std::size_t width) {
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) EXPECT_LE(line.size(), width) << line;
}

TEST(Guidance, EditDistanceCountsASwapOfNeighboursAsOneEdit) {
  EXPECT_EQ(edit_distance("trian", "train"), 1u);
  EXPECT_EQ(edit_distance("kitten", "sitting"), 3u);
  EXPECT_EQ(edit_distance("", "abc"), 3u);
  EXPECT_EQ(edit_distance("abc", ""), 3u);
  EXPECT_EQ(edit_distance("eval", "eval"), 0u);
  EXPECT_EQ(edit_distance("--sed", "--seeds"), 2u);
}

TEST(Guidance, TheClosestMatchIsATypoOfTheWordOrNothing) {
  const std::vector<std::string> verbs{"eval", "train", "compare", "clone", "inspect", "render", "validate"};
  EXPECT_EQ(closest_match("trian", verbs), "train");
  EXPECT_EQ(closest_match("comapre", verbs), "compare");
  EXPECT_EQ(closest_match("valdate", verbs), "validate");
  EXPECT_EQ(closest_match("frobnicate", verbs), "");
  EXPECT_EQ(closest_match("x", verbs), "");  // one letter is no typo of anything
  // Dashes do not make a word long enough for a far suggestion; a tie goes to the first candidate.
  EXPECT_EQ(closest_match("--sed", {"--seeds", "--seed"}), "--seed");
  EXPECT_EQ(closest_match("--frob", {"--force", "--out"}), "");
  EXPECT_EQ(closest_match("abcd", {"abce", "abcf"}), "abce");
}

TEST(Guidance, WrappedLinesFitTheWidthAndKeepWordsBreaksAndCommands) {
  const std::string text =
      "The main job, the paper's lane-keeping comparison of PCPO, CPO and PPO over five seeds:\n"
      "  kerb compare --task lane_keeping --algos pcpo,cpo,ppo --seeds 5 --out runs/compare --jobs 2\n"
      "\nA-single-word-longer-than-the-width-stays-whole then more";
  const std::string wrapped = wrap_text(text, 30);
  EXPECT_EQ(wrapped,
            "The main job, the paper's\nlane-keeping comparison of\nPCPO, CPO and PPO over five\nseeds:\n"
            "  kerb compare --task lane_keeping --algos pcpo,cpo,ppo --seeds 5 --out runs/compare --jobs 2\n"
            "\nA-single-word-longer-than-the-width-stays-whole\nthen more");
  EXPECT_EQ(wrap_text("short\n", 30), "short\n");
  EXPECT_EQ(wrap_text("", 30), "");
}

TEST(Guidance, HelpShowsTypesChoicesRangesDefaultsAndExclusionsWithinTheWidth) {
  CLI::App app{
      "A test program whose description is long enough that it has to be wrapped onto a second line"};
  app.formatter(std::make_shared<HelpFormatter>());
  std::string task = "a", out;
  int episodes = 3;
  bool resume = false, force = false;
  app.add_option("--task", task, "Preset")->check(CLI::IsMember({"a", "bb"}))->capture_default_str();
  app.add_option("--camera", task, "chase follows, top looks down")->check(CLI::IsMember({"chase", "top"}));
  app.add_option("--episodes", episodes, "Episodes of a rather long evaluation whose description wraps")
      ->check(CLI::Range(1, 10))
      ->capture_default_str();
  app.add_option("--out", out, "Folder")
      ->required()
      ->check(CLI::Validator([](std::string&) { return ""; }, "PATH"));
  CLI::Option* r = app.add_flag("--resume", resume, "Keep the finished runs");
  app.add_flag("--force", force, "Train again")->excludes(r);
  const std::string help = app.help();
  expect_lines_within(help, kHelpWidth);
  EXPECT_THAT(help, HasSubstr("--task TEXT"));
  EXPECT_THAT(help, HasSubstr("Preset. One of: a, bb. Default: a."));
  EXPECT_THAT(help, HasSubstr("chase follows, top looks down."));  // names every choice: not listed again
  EXPECT_THAT(help, Not(HasSubstr("One of: chase")));
  EXPECT_THAT(help, HasSubstr("From 1 to 10. Default: 3."));
  EXPECT_THAT(help, HasSubstr("--out PATH REQUIRED"));
  EXPECT_THAT(help, HasSubstr("Train again. Not with --resume."));
  EXPECT_THAT(help, Not(HasSubstr("INT:")));
}

TEST(Guidance, TheVerbsAreListedOneLineEach) {
  CLI::App app{"kerb"};
  app.formatter(std::make_shared<HelpFormatter>());
  app.add_subcommand("train", "Train a policy; writes a run folder (config, progress, checkpoints)")
      ->group("Verbs");
  app.add_subcommand("validate", "Fidelity study: the bicycle model against the Bullet physics car")
      ->group("Verbs");
  const std::string help = app.help();
  EXPECT_THAT(
      help,
      HasSubstr("Verbs:\n  train     Train a policy; writes a run folder (config, progress, checkpoints)\n"
                "  validate  Fidelity study"));
}

// A small kerb: the verbs train and compare, compare with a required --out.
class UsageErrorTest : public ::testing::Test {
 protected:
  UsageErrorTest() {
    app_.add_subcommand("train", "Train");
    CLI::App* compare = app_.add_subcommand("compare", "Compare");
    compare->add_option("--out", out_, "Folder")->required();
    compare->add_option("--seed", seed_, "Seed");
    compare->add_flag("--force", force_, "Again");
  }

  // Parses `line` and returns what a usage error reports (and checks the exit code, 2).
  std::string report(const std::string& line) {
    try {
      app_.parse(line);
    } catch (const CLI::ParseError& e) {
      std::ostringstream out;
      EXPECT_EQ(report_usage_error(app_, e, "kerb", out), 2);
      return out.str();
    }
    ADD_FAILURE() << "'" << line << "' parsed";
    return "";
  }

  CLI::App app_{"kerb"};
  std::string out_;
  int seed_ = 1;
  bool force_ = false;
};

TEST_F(UsageErrorTest, AnUnknownVerbNamesItselfAndTheClosestVerb) {
  EXPECT_EQ(report("trian"),
            "kerb: unknown command 'trian'. Did you mean 'train'? Run `kerb help` for the list.\n");
  EXPECT_EQ(report("frobnicate --out x"),
            "kerb: unknown command 'frobnicate'. Run `kerb help` for the list.\n");
  std::ostringstream out;
  EXPECT_EQ(report_unknown_verb(app_, "comprae", "kerb", out), 2);
  EXPECT_THAT(out.str(), HasSubstr("Did you mean 'compare'?"));
}

TEST_F(UsageErrorTest, EveryUnknownOptionComesBeforeTheMissingRequiredOne) {
  const std::string text = report("compare --frob --sed=3 --forse");
  const auto frob = text.find("kerb compare: unknown option '--frob'.\n");
  const auto sed = text.find("kerb compare: unknown option '--sed'. Did you mean '--seed'?\n");
  const auto forse = text.find("kerb compare: unknown option '--forse'. Did you mean '--force'?\n");
  const auto required = text.find("kerb compare: --out is required\n");
  ASSERT_NE(frob, std::string::npos) << text;
  ASSERT_NE(sed, std::string::npos) << text;
  ASSERT_NE(forse, std::string::npos) << text;
  ASSERT_NE(required, std::string::npos) << text;
  EXPECT_LT(frob, sed);
  EXPECT_LT(sed, forse);
  EXPECT_LT(forse, required);
  EXPECT_THAT(text, HasSubstr("Run `kerb help compare` for the options of kerb compare.\n"));
}

TEST_F(UsageErrorTest, UnknownOptionsAloneAreReportedOnceAndTheirValuesNotAsStrays) {
  const std::string text = report("compare --out x --sed 3");
  EXPECT_THAT(text, HasSubstr("unknown option '--sed'. Did you mean '--seed'?"));
  EXPECT_THAT(text, Not(HasSubstr("'3'")));
  EXPECT_THAT(text, Not(HasSubstr("not expected")));  // CLI11's own message for the same
  EXPECT_THAT(report("compare --out x stray"), HasSubstr("kerb compare: unexpected argument 'stray'."));
  EXPECT_THAT(report("--frob compare --out x"), HasSubstr("kerb: unknown option '--frob'."));
}

TEST_F(UsageErrorTest, OtherErrorsAreReportedWithWhereToReadTheOptions) {
  EXPECT_EQ(report("compare --out x --seed"),
            "kerb compare: --seed: 1 required INT missing\nRun `kerb help compare` for the options of kerb "
            "compare.\n");
}

}  // namespace
}  // namespace kerb::cli
