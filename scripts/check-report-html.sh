#!/usr/bin/env bash
# Opens a report.html from disk in headless Chromium with the network blocked, saves a screenshot,
# and fails if the page asked for anything beyond itself or the screenshot is blank.
#
#   scripts/check-report-html.sh REPORT.html OUT.png
#
# Needs Debian's `chromium` (apt-get install -y chromium) and python3 with PIL (python3-pil).
# Environment: CHROMIUM (browser binary, default chromium), WINDOW (default 1280,4000).
# Exit status: 0 the page passed, 1 it failed a check, 2 bad usage or a missing tool.
#
# How a fetch is caught, two independent ways:
# - Chromium's NetLog (--log-net-log) records every URL request; one whose network isolation key
#   is the file:// page and whose URL is not file: or data: is the page reaching out. Chromium's
#   own background requests (time sync, accounts) carry other keys: they are listed, not failed,
#   and the resolver and proxy rules below stop them anyway.
# - The page carries a Content-Security-Policy that blocks any fetch before it reaches the
#   network; the browser logs each block (and any other console message) to stderr, which
#   --log-level=0 turns on. The page has no script, so any console message fails the check.
set -euo pipefail

usage() {
    echo "usage: $0 REPORT.html OUT.png" >&2
    exit 2
}
[ $# -eq 2 ] || usage
[ -f "$1" ] || { echo "error: no such file: $1" >&2; exit 2; }
chromium=${CHROMIUM:-chromium}
window=${WINDOW:-1280,4000}
command -v "$chromium" >/dev/null || {
    echo "error: $chromium not found (Debian: apt-get install -y chromium)" >&2
    exit 2
}
python3 -c 'import PIL' 2>/dev/null || {
    echo "error: python3 with PIL is needed to inspect the screenshot (apt-get install -y python3-pil)" >&2
    exit 2
}

page_uri=$(python3 -c 'import pathlib, sys; print(pathlib.Path(sys.argv[1]).resolve().as_uri())' "$1")
png=$(realpath -m "$2")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
rm -f "$png"

status=0
timeout 120 "$chromium" \
    --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$work/profile" \
    --host-resolver-rules="MAP * ~NOTFOUND" --proxy-server=127.0.0.1:9 \
    --enable-logging=stderr --log-level=0 \
    --log-net-log="$work/netlog.json" \
    --screenshot="$png" --window-size="$window" \
    "$page_uri" >"$work/chromium.log" 2>&1 || status=$?
if [ "$status" -ne 0 ] || [ ! -s "$png" ]; then
    echo "FAIL: chromium exited with status $status and wrote no screenshot; its log:" >&2
    tail -n 30 "$work/chromium.log" >&2
    exit 1
fi

python3 - "$work/netlog.json" "$work/chromium.log" "$png" <<'PY'
import json, re, sys
from PIL import Image, ImageChops

netlog_path, log_path, png_path = sys.argv[1:4]
failures = []

# 1. Requests the page made (NetLog).
try:
    netlog = json.load(open(netlog_path))
except (OSError, ValueError) as e:
    failures.append(f"no readable NetLog ({e}): cannot prove the page fetched nothing")
    netlog = {"constants": {"logEventTypes": {}}, "events": []}
start_job = netlog["constants"]["logEventTypes"].get("URL_REQUEST_START_JOB")
page_requests, browser_requests = set(), set()
for event in netlog["events"]:
    params = event.get("params", {})
    if event.get("type") != start_job or "url" not in params:
        continue
    url = params["url"]
    if url.startswith(("file:", "data:", "about:", "chrome:")):
        continue
    if "file://" in str(params.get("network_isolation_key", "")):
        page_requests.add(url)
    else:
        browser_requests.add(url)
for url in sorted(page_requests):
    failures.append(f"the page requested {url}")
if browser_requests:
    print(f"note: {len(browser_requests)} background request(s) by Chromium itself, blocked by "
          "the resolver/proxy rules (not the page's): " + ", ".join(sorted(browser_requests)))

# 2. Console messages: CSP blocks, failed loads, anything else.
for line in open(log_path, errors="replace"):
    if ":CONSOLE" in line or "net::ERR_" in line:
        failures.append("console: " + line.strip()[:300])

# 3. A blank screenshot: (almost) every pixel the background colour.
image = Image.open(png_path).convert("RGB")
width, height = image.size
colour_counts = image.getcolors(maxcolors=1 << 24)
count, background = max(colour_counts)
# Per pixel, the largest channel difference from the background; "ink" where it exceeds 40.
diff = ImageChops.difference(image, Image.new("RGB", image.size, background))
r, g, b = diff.split()
mask = ImageChops.lighter(ImageChops.lighter(r, g), b).point(lambda v: 255 if v > 40 else 0)
ink_fraction = mask.histogram()[255] / (width * height)
box = mask.getbbox()
reach = box[3] if box else 0
print(f"screenshot {width}x{height}: {100 * ink_fraction:.1f} % of pixels differ from the "
      f"background {background}, {len(colour_counts)} colours, content down to y = {reach} px")
if ink_fraction < 0.01 or len(colour_counts) < 8:
    failures.append(f"the screenshot is blank ({100 * ink_fraction:.2f} % ink, "
                    f"{len(colour_counts)} colours)")

if failures:
    for f in failures:
        print("FAIL: " + f, file=sys.stderr)
    sys.exit(1)
print(f"OK: {png_path}")
PY
