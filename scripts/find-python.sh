#!/usr/bin/env bash
# Prints the path of a Python >= 3.12 (dolfinx 0.11 needs it), or explains what to install.
set -u
ok() { "$1" -c 'import sys, venv; sys.exit(0 if sys.version_info >= (3, 12) else 1)' 2>/dev/null; }
candidates=()
[ -n "${MEFX_PYTHON:-}" ] && candidates+=("$MEFX_PYTHON")
for name in python3.12 python3.13 python3; do
  p=$(command -v "$name" 2>/dev/null) && candidates+=("$p")
done
root=$(pyenv root 2>/dev/null || echo "$HOME/.pyenv")
for p in "$root"/versions/3.12*/bin/python3 "$root"/versions/3.13*/bin/python3; do
  [ -x "$p" ] && candidates+=("$p")
done
for p in "${candidates[@]}"; do
  if ok "$p"; then echo "$p"; exit 0; fi
done
cat >&2 <<'MSG'
mefx needs Python >= 3.12 (with venv) and none was found.
Looked at: $MEFX_PYTHON, python3.13, python3.12, python3 on PATH, and pyenv's versions/3.12*, 3.13*.
Install one, e.g. `apt-get install python3.13 python3.13-venv` (Debian 13) or
`pyenv install 3.12`, or point MEFX_PYTHON at an existing interpreter.
MSG
exit 1
