#!/usr/bin/env bash
# The browser test of the web viewer (web/): builds a sample pyramid, runs `cdp serve` on it
# and drives the viewer in headless Chromium. Installs what it needs when it is missing:
# Debian's chromium (/usr/bin/chromium) and playwright-core (npm, into web/test; it
# downloads no browser). Writes docs/viewer-level1.png and docs/viewer-level4.png.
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

if [ ! -f web/test/node_modules/playwright-core/package.json ]; then
  echo "browser-test: installing playwright-core into web/test" >&2
  # From web/test/package-lock.json; playwright-core brings no browser of its own.
  npm ci --prefix web/test --no-audit --no-fund --loglevel=error
fi

exec node web/test/viewer.test.mjs "$@"
