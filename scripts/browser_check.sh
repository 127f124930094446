#!/usr/bin/env bash
# Opens an eval report in a real headless browser (Debian's Chromium) and checks that every
# image loads and the console shows no error; saves a full-page screenshot.
#
#   bash scripts/browser_check.sh [REPORT_DIR [SCREENSHOT]]
#   bash scripts/browser_check.sh runs/paper/report docs/report.png
#
# Defaults: runs/quick/report and REPORT_DIR/screenshot.png. Installs chromium (apt) and
# checks for Node.js (>= 20) if missing. Exits non-zero on a broken image or a console error.
set -euo pipefail
cd "$(dirname "$0")/.."
report=${1:-runs/quick/report}
shot=${2:-$report/screenshot.png}
[ -f "$report/index.html" ] || { echo "browser_check: $report/index.html: no such file (run eval first)" >&2; exit 2; }
if ! command -v chromium >/dev/null 2>&1; then
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "browser_check: installing chromium ..."
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
fi
command -v node >/dev/null 2>&1 || { echo "browser_check: needs Node.js >= 20 (apt-get install nodejs)" >&2; exit 2; }
flag=--experimental-websocket
node -e 'process.exit(typeof WebSocket === "undefined" ? 1 : 0)' 2>/dev/null && flag=
exec node $flag scripts/browser_check.mjs "$report/index.html" "$shot"
