// kerb compare's report.html from a hand-made content: the summary's cells, the links, what is left
// out and why, and that nothing comes from the network.
#include "report.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

namespace kerb::cli {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

SummaryTable table() {
  SummaryTable t;
  t.title = "kerb compare: lane_keeping";
  t.description = "2 epochs, seeds 1, 2, risk limit 1.";
  t.command = "kerb compare --task lane_keeping --algos pcpo,ppo --out <dir>";
  t.algorithms = {"PCPO", "PPO"};
  t.rows = {{"runs", {"2", "2"}}, {"final evaluation mean |d| (m)", {"0.1000 (0.0500 to 0.1500)", "–"}}};
  t.notes = "A final value is a **mean**; per run: `final_eval.csv`.";
  return t;
}

ReportContent content() {
  ReportContent c;
  c.table = table();
  c.files = {"summary.md", "curves.csv"};
  c.figures = {"figures/compare.png", "figures/risk.png"};
  c.video = "pcpo_seed1.mp4";
  c.video_poster = "pcpo_seed1.png";
  c.video_title = "pcpo seed 1";
  c.runs = {{"pcpo seed 1", "runs/pcpo_seed1", "abc123"}, {"ppo seed 1", "runs/ppo_seed1", ""}};
  c.settings = "algorithms = [\"pcpo\", \"ppo\"]\n[env]\nroad = \"a<b>.csv\"\n";
  c.kerb_version = "0.1.0";
  c.git_commit = "abc123";
  return c;
}

TEST(Report, SummaryMdAndReportShowTheSameCells) {
  const std::string md = summary_md(table());
  EXPECT_THAT(md, HasSubstr("| final evaluation mean \\|d\\| (m) | 0.1000 (0.0500 to 0.1500) | – | \n"));
  const std::string html = report_html(content());
  EXPECT_THAT(html, HasSubstr("<tr><th>final evaluation mean |d| (m)</th><td class=\"number\">0.1000 (0.0500 to "
                              "0.1500)</td><td class=\"number\">–</td></tr>"));
  EXPECT_THAT(html, HasSubstr("<th>PCPO</th><th>PPO</th>"));
  EXPECT_THAT(html, HasSubstr("<code>kerb compare --task lane_keeping --algos pcpo,ppo --out &lt;dir&gt;</code>"));
  EXPECT_THAT(html, HasSubstr("A final value is a <strong>mean</strong>; per run: <code>final_eval.csv</code>."));
}

TEST(Report, LinksFiguresVideoRunsAndSettingsRelatively) {
  const std::string html = report_html(content());
  EXPECT_THAT(html, HasSubstr("<img src=\"figures/compare.png\""));
  EXPECT_THAT(html, HasSubstr("<img src=\"figures/risk.png\""));
  EXPECT_THAT(html, HasSubstr("<video controls preload=\"auto\" poster=\"pcpo_seed1.png\" src=\"pcpo_seed1.mp4\">"));
  EXPECT_THAT(html, HasSubstr("<a href=\"runs/pcpo_seed1/progress.csv\">progress.csv</a>"));
  EXPECT_THAT(html, HasSubstr("<a href=\"runs/ppo_seed1/config.toml\">config.toml</a>"));
  EXPECT_THAT(html, HasSubstr("<a href=\"runs/ppo_seed1/train.log\">train.log</a>"));
  EXPECT_THAT(html, HasSubstr("<code>unknown</code>"));  // ppo seed 1's commit
  EXPECT_THAT(html, HasSubstr("<a href=\"curves.csv\">curves.csv</a>"));
  EXPECT_THAT(html, HasSubstr("road = &quot;a&lt;b&gt;.csv&quot;"));
  EXPECT_THAT(html, HasSubstr("kerb 0.1.0, git commit <code>abc123</code>"));
  EXPECT_THAT(html, HasSubstr("<p id=\"kerb-status\">"));
  EXPECT_THAT(html, HasSubstr("document.getElementById('kerb-status')"));
  // Self-contained: no address of another host, no stylesheet or script file.
  EXPECT_THAT(html, Not(HasSubstr("http")));
  EXPECT_THAT(html, Not(HasSubstr("<link")));
  EXPECT_THAT(html, Not(HasSubstr("<script src")));
}

TEST(Report, SaysWhatItLeavesOut) {
  ReportContent c = content();
  c.figures.clear();
  c.figures_left_out = "not drawn (--no-plots)";
  c.video.clear();
  c.video_poster.clear();
  c.video_left_out = "not rendered (--no-video)";
  const std::string html = report_html(c);
  EXPECT_THAT(html, HasSubstr("No figures: not drawn (--no-plots)."));
  EXPECT_THAT(html, HasSubstr("No video: not rendered (--no-video)."));
  EXPECT_THAT(html, Not(HasSubstr("<img")));
  EXPECT_THAT(html, Not(HasSubstr("<video")));
}

TEST(Report, EscapesAndEncodes) {
  EXPECT_EQ(html_escape("a<b> & \"c\" 'd'"), "a&lt;b&gt; &amp; &quot;c&quot; &#39;d&#39;");
  EXPECT_EQ(markdown_inline_html("`a**b` **c** <d>"), "<code>a**b</code> <strong>c</strong> &lt;d&gt;");
  EXPECT_EQ(markdown_inline_html("**open"), "<strong>open</strong>");
  ReportContent c = content();
  c.figures = {"figures/a b.png"};
  EXPECT_THAT(report_html(c), HasSubstr("<img src=\"figures/a%20b.png\" alt=\"figures/a b.png\">"));
}

}  // namespace
}  // namespace kerb::cli
