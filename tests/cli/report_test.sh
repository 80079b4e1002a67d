#!/usr/bin/env bash
# kerb compare's report.html opened in headless Chromium: a small real comparison's page shows
# summary.md's numbers, every figure and the final policy's video load (the page's own script says
# so in #kerb-status), and a screenshot of it is not blank; with --no-plots --no-video the page says
# what it leaves out. Chromium is a declared test dependency (./install-deps.sh): without it this
# test fails, it does not skip.
# Usage: report_test.sh PATH/TO/kerb
set -uo pipefail
kerb="$(realpath -- "$1")"
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }

chromium=$(command -v chromium || command -v chromium-browser || true)
if [ -z "$chromium" ]; then
  echo "FAIL: chromium is not installed; it is a test dependency of report.html (run ./install-deps.sh)"
  exit 1
fi
python=/usr/bin/python3
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# Headless Chromium on a file: its DOM once the page's script has run (virtual time: the page's
# loads finish before the dump), or a screenshot. Its own profile, so that parallel tests do not share one.
browse() {
  timeout 180 "$chromium" --headless --no-sandbox --disable-gpu --user-data-dir="$tmp/profile" \
    --virtual-time-budget=10000 "$@" 2>>"$tmp/chromium.err"
}
# The text of the page's status element in Chromium's DOM dump.
status_of() {
  browse --dump-dom "file://$1" | sed -n 's:.*<p id="kerb-status">\(.*\)</p>.*:\1:p'
}

# A small real comparison: 2 runs of 2 epochs, the figures and the video.
cmp=(--algos pcpo,ppo --seeds 1 --epochs 2 --set train.iterations_per_epoch=2 --set env.max_episode_steps=20
  --final-eval-episodes 20)
if ! "$kerb" compare --out "$tmp/cmp" "${cmp[@]}" >"$tmp/compare.log" 2>&1; then
  fail "kerb compare failed:"; sed 's/^/    /' "$tmp/compare.log"; exit 1
fi
report="$tmp/cmp/report.html"
[ -s "$report" ] || { fail "kerb compare wrote no report.html"; exit 1; }
grep -q "report in $tmp/cmp/report.html" "$tmp/compare.log" || fail "kerb compare does not say where the report is"

# The summary table: the same labels and cells as summary.md's, row by row.
if ! "$python" - "$tmp/cmp/summary.md" "$report" <<'EOF'; then
import html, re, sys
md = [l for l in open(sys.argv[1], encoding="utf-8") if l.startswith("| ") and not l.startswith("| | ")]
md = [[c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", l)[1:-1]] for l in md]
page = open(sys.argv[2], encoding="utf-8").read()
rows = re.findall(r"<tr><th>([^<]*)</th>((?:<td class=\"number\">[^<]*</td>)+)</tr>", page)
rows = [[html.unescape(h)] + [html.unescape(c) for c in re.findall(r">([^<]*)</td>", cells)] for h, cells in rows]
if not md or md != rows:
    print("summary.md:", md, "\nreport.html:", rows, sep="\n")
    sys.exit(1)
EOF
  fail "report.html's summary table is not summary.md's"
fi
# Relative links only, to files that exist: figures, video and still, every run's files, settings.
figures=$(ls "$tmp/cmp/figures"/*.png | wc -l)
[ "$(grep -c '<img src="figures/' "$report")" = "$figures" ] || fail "report.html does not show all $figures figures"
grep -q '<video controls preload="auto" poster="pcpo_seed1.png" src="pcpo_seed1.mp4">' "$report" \
  || fail "report.html has no video of pcpo seed 1 with its still as poster"
for f in runs/pcpo_seed1/progress.csv runs/ppo_seed1/config.toml runs/ppo_seed1/train.log compare.toml summary.md; do
  grep -q "href=\"$f\"" "$report" || fail "report.html does not link $f"
done
for f in $(grep -o '\(href\|src\|poster\)="[^"]*"' "$report" | sed 's/^[a-z]*="\(.*\)"$/\1/' | sort -u); do
  case "$f" in
    *:*|/*) fail "report.html links '$f', not a relative path" ;;
    *) [ -e "$tmp/cmp/$f" ] || fail "report.html links '$f', which does not exist" ;;
  esac
done
grep -q "git commit <code>[0-9a-f]\{7,\}" "$report" || grep -q "git commit <code>unknown" "$report" \
  || fail "report.html does not name kerb's git commit"

# In Chromium: every image and the video load. Debian's chromium plays H.264; a build without the
# codec is reported by the page as "codec: this browser does not play H.264", and then only the
# video file itself can be checked, which this test says instead of passing silently.
status=$(status_of "$report")
if [ "$status" = "loaded: $figures images, 1 video; failed: none" ]; then
  echo "ok: chromium loaded report.html's $figures images and played its H.264 video: $status"
elif grep -q "codec: this browser does not play H.264" <<<"$status"; then
  echo "NOTE: this chromium cannot play H.264 (status: $status); the video is checked as a file only"
  head -c 12 "$tmp/cmp/pcpo_seed1.mp4" | grep -q ftyp || fail "pcpo_seed1.mp4 is not an MP4 file"
  grep -q "^loaded: $figures images, 0 videos; failed: video pcpo_seed1.mp4 " <<<"$status" \
    || fail "report.html's images did not all load: $status"
else
  fail "report.html in chromium: status '$status', expected 'loaded: $figures images, 1 video; failed: none'"
  sed 's/^/    /' "$tmp/chromium.err" | tail -5
fi

# A screenshot of the page: a 1200 x 2000 PNG with more than a blank page's colours.
browse --screenshot="$tmp/shot.png" --window-size=1200,2000 "file://$report" >/dev/null
if ! "$python" - "$tmp/shot.png" <<'EOF'; then
import sys
import matplotlib.image as image
import numpy as np
pixels = image.imread(sys.argv[1])
colours = len(np.unique(pixels.reshape(-1, pixels.shape[-1]), axis=0))
print(f"screenshot {pixels.shape[1]} x {pixels.shape[0]}, {colours} colours")
sys.exit(0 if pixels.shape[:2] == (2000, 1200) and colours > 100 else 1)
EOF
  fail "the screenshot of report.html is missing or blank"
fi

# --no-plots --no-video: the page says what it leaves out, and what is left loads.
if ! "$kerb" compare --out "$tmp/cmp" --resume --no-plots --no-video "${cmp[@]}" >"$tmp/resume.log" 2>&1; then
  fail "kerb compare --resume --no-plots --no-video failed:"; sed 's/^/    /' "$tmp/resume.log"
fi
grep -q "No figures: not drawn (--no-plots)." "$report" || fail "report.html does not say --no-plots left the figures out"
grep -q "No video: not rendered (--no-video)." "$report" || fail "report.html does not say --no-video left the video out"
if grep -q "<img\|<video" "$report"; then fail "report.html shows figures or a video after --no-plots --no-video"; fi
status=$(status_of "$report")
[ "$status" = "loaded: 0 images, 0 videos; failed: none" ] || fail "report.html without figures and video: status '$status'"

if [ "$failures" -gt 0 ]; then
  echo "$failures failure(s)"
  exit 1
fi
echo "report.html: all checks passed"
