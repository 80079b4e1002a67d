// kerb compare's report.html: summary.md's table, the figures, the final policy's video, every run's
// files, the settings and the build, on one self-contained page (relative links only, inline CSS
// and script, nothing from the network) that opens from the comparison folder.
#pragma once

#include <string>
#include <vector>

#include "comparison.hpp"

namespace kerb::cli {

/// One run's line of the report.
struct ReportRun {
  std::string label;       ///< e.g. "pcpo seed 1"
  std::string folder;      ///< relative to the comparison folder, e.g. "runs/pcpo_seed1"
  std::string git_commit;  ///< of the build that trained it (its run.toml); "" when unknown
};

/// What report.html shows. Paths are relative to the comparison folder.
struct ReportContent {
  SummaryTable table;                   ///< summary.md's table (summary_table)
  std::vector<std::string> files;       ///< the comparison's own files to link: summary.md, curves.csv, ...
  std::vector<std::string> figures;     ///< e.g. "figures/compare.png", in the order shown
  std::string figures_left_out;         ///< why there are no figures (e.g. "--no-plots"); "" when drawn
  std::string video;                    ///< e.g. "pcpo_seed1.mp4"; "" when there is none
  std::string video_poster;             ///< the still shown before the video plays; "" for none
  std::string video_title;              ///< e.g. "PCPO seed 1"
  std::string video_left_out;           ///< why there is no video (e.g. "--no-video"); "" when rendered
  std::vector<ReportRun> runs;          ///< every run of the comparison
  std::string settings;                 ///< compare.toml's text
  std::string kerb_version;             ///< of the build that wrote the report
  std::string git_commit;               ///< of the build that wrote the report
};

/// The page. Its script writes into <p id="kerb-status"> once every <img> and <video> has loaded or
/// failed: "loaded: 5 images, 1 video; failed: none", or the failures, a video's with its
/// MediaError and, when the browser cannot play H.264, "codec: this browser does not play H.264".
std::string report_html(const ReportContent& content);

/// Text with &, <, >, " and ' as HTML entities.
std::string html_escape(const std::string& text);

/// summary_table's notes in HTML: escaped, **bold** as <strong> and `code` as <code>.
std::string markdown_inline_html(const std::string& markdown);

}  // namespace kerb::cli
