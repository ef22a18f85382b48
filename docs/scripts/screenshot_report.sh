#!/bin/sh
# Screenshot report.html in a headless browser, to look at it as a reader would.
#
#   docs/scripts/screenshot_report.sh [REPORT] [OUT.png] [HEIGHT]
#
# REPORT defaults to out/report.html, OUT.png to report.png beside it, HEIGHT (px) to 4000
# (the page is 1280 px wide; a taller window shows more of it). Optional: needs Debian's
# chromium (apt-get install -y chromium), which is a tool for looking, not a dependency of
# slungload. The 3-D viewers draw with WebGL; --disable-gpu keeps chromium on its software
# renderer, so the script works on machines without a display or GPU.
set -eu
report=${1:-out/report.html}
shot=${2:-$(dirname "$report")/report.png}
height=${3:-4000}
[ -f "$report" ] || { echo "screenshot_report.sh: no report at $report" >&2; exit 2; }
command -v chromium >/dev/null || { echo "screenshot_report.sh: chromium not found (apt-get install -y chromium)" >&2; exit 2; }
url="file://$(cd "$(dirname "$report")" && pwd)/$(basename "$report")"
chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --virtual-time-budget=20000 \
    --window-size=1280,"$height" --screenshot="$shot" "$url" 2>/dev/null
echo "$shot"
