// kerb compare's report.html (see report.hpp).
#include "report.hpp"

#include <fmt/format.h>

#include <cctype>
#include <string>

namespace kerb::cli {
namespace {

// A relative path for an href or src: characters outside [A-Za-z0-9._/-] percent-encoded.
std::string url_path(const std::string& path) {
  std::string out;
  for (const unsigned char c : path) {
    if (std::isalnum(c) || c == '.' || c == '_' || c == '/' || c == '-')
      out += static_cast<char>(c);
    else
      out += fmt::format("%{:02X}", c);
  }
  return out;
}

std::string link(const std::string& path, const std::string& text) {
  return fmt::format("<a href=\"{}\">{}</a>", url_path(path), html_escape(text));
}

constexpr const char* kStyle = R"(body { font-family: sans-serif; margin: 2em auto; max-width: 1100px; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #eee; }
td.number { font-variant-numeric: tabular-nums; }
figure { display: inline-block; margin: 0.5em; }
figure img { max-width: 520px; border: 1px solid #ccc; }
video { max-width: 100%; border: 1px solid #ccc; }
pre { background: #f6f6f6; padding: 1em; overflow-x: auto; font-size: 0.85em; }
.left-out { color: #666; font-style: italic; }
#kerb-status { font-family: monospace; }
)";

// Counts the <img> and <video> elements as they load or fail and writes the result into
// #kerb-status once none is pending. An image has loaded when complete with a natural width, a
// video when it has decoded its first frame (readyState >= 2, 'loadeddata') of a known width.
constexpr const char* kScript = R"((function () {
  var status = document.getElementById('kerb-status');
  var images = Array.prototype.slice.call(document.images);
  var videos = Array.prototype.slice.call(document.getElementsByTagName('video'));
  var pending = images.length + videos.length, loadedImages = 0, loadedVideos = 0, failed = [];
  function plural(n, word) { return n + ' ' + word + (n === 1 ? '' : 's'); }
  function report() {
    status.textContent = 'loaded: ' + plural(loadedImages, 'image') + ', ' + plural(loadedVideos, 'video') +
      '; failed: ' + (failed.length ? failed.join('; ') : 'none');
  }
  function settle(ok, onLoaded, failure) {
    var done = false;
    return function (event) {
      if (done) return;
      done = true;
      if (ok(event)) onLoaded(); else failed.push(failure());
      if (--pending === 0) report();
    };
  }
  function videoFailure(v) {
    var names = {1: 'MEDIA_ERR_ABORTED', 2: 'MEDIA_ERR_NETWORK', 3: 'MEDIA_ERR_DECODE', 4: 'MEDIA_ERR_SRC_NOT_SUPPORTED'};
    var e = v.error, text = 'video ' + v.getAttribute('src') + ' (' +
      (e ? (names[e.code] || 'code ' + e.code) + (e.message ? ': ' + e.message : '') : 'no error given') + ')';
    // libx264's High profile, as kerb writes it: '' means this browser has no H.264 decoder.
    if (v.canPlayType('video/mp4; codecs="avc1.640028"') === '') text += ' codec: this browser does not play H.264';
    return text;
  }
  images.forEach(function (img) {
    var s = settle(function () { return img.complete && img.naturalWidth > 0; },
                   function () { loadedImages++; }, function () { return 'image ' + img.getAttribute('src'); });
    if (img.complete) s(); else { img.addEventListener('load', s); img.addEventListener('error', s); }
  });
  videos.forEach(function (v) {
    var s = settle(function () { return v.readyState >= 2 && v.videoWidth > 0; },
                   function () { loadedVideos++; }, function () { return videoFailure(v); });
    if (v.readyState >= 2 || v.error) s(); else { v.addEventListener('loadeddata', s); v.addEventListener('error', s); }
  });
  if (pending === 0) report();
})();
)";

}  // namespace

std::string html_escape(const std::string& text) {
  std::string out;
  for (const char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string markdown_inline_html(const std::string& markdown) {
  std::string out;
  bool bold = false, code = false;
  for (std::size_t k = 0; k < markdown.size(); ++k) {
    if (markdown[k] == '`') {
      out += code ? "</code>" : "<code>";
      code = !code;
    } else if (!code && markdown.compare(k, 2, "**") == 0) {
      out += bold ? "</strong>" : "<strong>";
      bold = !bold;
      ++k;
    } else {
      out += html_escape(std::string(1, markdown[k]));
    }
  }
  if (code) out += "</code>";  // unbalanced input still gives balanced tags
  if (bold) out += "</strong>";
  return out;
}

std::string report_html(const ReportContent& c) {
  const SummaryTable& t = c.table;
  std::string out = "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n";
  out += fmt::format("<title>{}</title>\n<style>\n{}</style>\n</head>\n<body>\n", html_escape(t.title), kStyle);
  out += fmt::format("<h1>{}</h1>\n<p>{}</p>\n<p>Command: <code>{}</code></p>\n", html_escape(t.title),
                     html_escape(t.description), html_escape(t.command));
  out += "<p id=\"kerb-status\">loading the images and the video…</p>\n";

  out += "<h2>Summary</h2>\n<table>\n<tr><th></th>";
  for (const auto& a : t.algorithms) out += "<th>" + html_escape(a) + "</th>";
  out += "</tr>\n";
  for (const auto& row : t.rows) {
    out += "<tr><th>" + html_escape(row.label) + "</th>";
    for (const auto& cell : row.cells) out += "<td class=\"number\">" + html_escape(cell) + "</td>";
    out += "</tr>\n";
  }
  out += "</table>\n<p>" + markdown_inline_html(t.notes) + "</p>\n";
  if (!c.files.empty()) {
    out += "<p>Files:";
    for (std::size_t k = 0; k < c.files.size(); ++k) out += (k ? ", " : " ") + link(c.files[k], c.files[k]);
    out += "</p>\n";
  }

  out += "<h2>Figures</h2>\n";
  if (!c.figures_left_out.empty()) {
    out += "<p class=\"left-out\">No figures: " + html_escape(c.figures_left_out) + ".</p>\n";
  } else {
    for (const auto& f : c.figures)
      out += fmt::format("<figure><a href=\"{0}\"><img src=\"{0}\" alt=\"{1}\"></a><figcaption>{1}</figcaption></figure>\n",
                         url_path(f), html_escape(f));
  }

  out += "<h2>Final policy" + (c.video_title.empty() ? "" : ": " + html_escape(c.video_title)) + "</h2>\n";
  if (!c.video_left_out.empty()) {
    out += "<p class=\"left-out\">No video: " + html_escape(c.video_left_out) + ".</p>\n";
  } else {
    out += "<video controls preload=\"auto\"";
    if (!c.video_poster.empty()) out += fmt::format(" poster=\"{}\"", url_path(c.video_poster));
    out += fmt::format(" src=\"{}\"></video>\n<p>{}", url_path(c.video), link(c.video, c.video));
    if (!c.video_poster.empty()) out += ", still " + link(c.video_poster, c.video_poster);
    out += "</p>\n";
  }

  out += "<h2>Runs</h2>\n<table>\n<tr><th>run</th><th>files</th><th>trained by commit</th></tr>\n";
  for (const auto& r : c.runs) {
    std::string files;
    for (const char* f : {"progress.csv", "config.toml", "train.log", "run.toml", "iterations.csv"})
      files += (files.empty() ? "" : ", ") + link(r.folder + "/" + f, f);
    out += fmt::format("<tr><td>{}</td><td>{}</td><td><code>{}</code></td></tr>\n", link(r.folder + "/", r.label),
                       files, html_escape(r.git_commit.empty() ? "unknown" : r.git_commit));
  }
  out += "</table>\n";

  out += "<h2>Settings</h2>\n<p>" + link("compare.toml", "compare.toml") + ", the settings of every run:</p>\n";
  out += "<pre>" + html_escape(c.settings) + "</pre>\n";
  out += fmt::format("<h2>Build</h2>\n<p>Written by kerb {}, git commit <code>{}</code>.</p>\n",
                     html_escape(c.kerb_version), html_escape(c.git_commit));
  out += fmt::format("<script>\n{}</script>\n</body>\n</html>\n", kScript);
  return out;
}

}  // namespace kerb::cli
