#!/usr/bin/env bash
# The browser tests, in headless Chromium against a real `cdp serve`:
#   web/test/viewer.test.mjs  the web viewer (web/): docs/viewer-level1.png, -level4.png, -zoom.png
#   web/test/cesium.test.mjs  the Cesium terrain routes in CesiumJS: docs/cesium-valley.png
# `scripts/browser-test.sh` runs both; `scripts/browser-test.sh viewer|cesium [NODE-ARGS]` one.
# Installs what they need when it is missing: Debian's chromium (/usr/bin/chromium), PROJ's
# cs2cs (proj-bin, the Cesium test's independent reprojection), and the npm packages of
# web/test/package-lock.json into web/test (playwright-core, which downloads no browser, and
# cesium).
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

if [ ! -x /usr/bin/chromium ]; then
  echo "browser-test: installing Debian's chromium" >&2
  export DEBIAN_FRONTEND=noninteractive
  as_root apt-get update -qq
  as_root apt-get install -y -qq chromium >/dev/null
fi

if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  echo "browser-test: installing Node.js and npm" >&2
  export DEBIAN_FRONTEND=noninteractive
  as_root apt-get update -qq
  as_root apt-get install -y -qq nodejs npm >/dev/null
fi

if ! command -v cs2cs >/dev/null; then
  echo "browser-test: installing Debian's proj-bin (cs2cs)" >&2
  export DEBIAN_FRONTEND=noninteractive
  as_root apt-get update -qq
  as_root apt-get install -y -qq proj-bin >/dev/null
fi

if [ ! -f web/test/node_modules/playwright-core/package.json ] ||
  [ ! -f web/test/node_modules/cesium/Build/Cesium/Cesium.js ]; then
  echo "browser-test: installing playwright-core and cesium into web/test" >&2
  # Exactly web/test/package-lock.json; playwright-core brings no browser of its own.
  npm ci --prefix web/test --no-audit --no-fund --loglevel=error
fi

case "${1:-}" in
  viewer | cesium)
    which=$1
    shift
    exec node "web/test/$which.test.mjs" "$@"
    ;;
esac
node web/test/viewer.test.mjs "$@"
node web/test/cesium.test.mjs "$@"
