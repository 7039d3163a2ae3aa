#!/usr/bin/env bash
# Installs the browser tests' npm packages into tests/web/node_modules, exactly as
# tests/web/package-lock.json pins them (`npm ci`), unless they are there already.
# No browser is downloaded: the tests drive Debian's /usr/bin/chromium.
set -euo pipefail
cd "$(dirname "$0")/../tests/web"
stamp=node_modules/.vlic-package-lock.json
if [ -f "$stamp" ] && cmp -s package-lock.json "$stamp"; then
  echo "web-deps: tests/web/node_modules matches package-lock.json"
  exit 0
fi
echo "web-deps: npm ci in tests/web"
PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error
cp package-lock.json "$stamp"
