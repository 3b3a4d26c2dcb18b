#!/usr/bin/env bash
# Make sure a headless chromium is there for the browser tests (tests/browser.py).
# Found: nothing to do. Missing: installed from Debian's packages when we are root with
# apt-get; otherwise say so (the browser tests then skip, naming why).
set -euo pipefail
for c in chromium chromium-browser google-chrome; do
    if command -v "$c" >/dev/null 2>&1; then exit 0; fi
done
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "mefx: installing Debian's chromium for the browser tests"
    log=$(mktemp)
    if ! { apt-get install -y -q --no-install-recommends chromium >"$log" 2>&1 ||
           { apt-get update -q >>"$log" 2>&1 &&
             apt-get install -y -q --no-install-recommends chromium >>"$log" 2>&1; }; }; then
        tail -5 "$log" >&2
        echo "mefx: could not install chromium; the browser tests will skip" >&2
    fi
    rm -f "$log"
else
    echo "mefx: no chromium (install Debian's 'chromium' package); the browser tests will skip" >&2
fi
