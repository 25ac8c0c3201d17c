#!/usr/bin/env bash
# Creates the Python virtual environment of cdp-bench's peers at .venv in the repository
# root and installs crates/bench/peers/requirements.txt into it (binary wheels only, so no
# compiler is needed). Idempotent: does nothing when every pinned requirement is already
# installed. Prints the venv's python path on the last line.
#
# Needs only CPython >= 3.10 with pip. Choose the interpreter with PYTHON=/path/to/python3.
# When `python -m venv` cannot seed pip (Debian without python3-venv), the venv is created
# without pip and the interpreter's own pip installs into it (`pip --python`, pip >= 22.3).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
req="$root/crates/bench/peers/requirements.txt"
python="${PYTHON:-python3}"
vpy="$venv/bin/python"

die() {
    echo "setup-python: error: $*" >&2
    exit 1
}

command -v "$python" >/dev/null 2>&1 || die "'$python' not found (install Python >= 3.10 or set PYTHON)"
"$python" -c 'import sys; sys.exit(sys.version_info < (3, 10))' ||
    die "$("$python" -V 2>&1) is too old: Python >= 3.10 is needed"
[ -f "$req" ] || die "$req is missing"

# Exit status 0 when every `name==version` line of the requirements is installed in the venv.
satisfied() {
    [ -x "$vpy" ] || return 1
    "$vpy" - "$req" <<'PY' >/dev/null 2>&1
import sys
from importlib.metadata import PackageNotFoundError, version

for line in open(sys.argv[1]):
    line = line.split("#", 1)[0].strip()
    if not line:
        continue
    name, _, want = line.partition("==")
    try:
        if version(name.strip()) != want.strip():
            sys.exit(1)
    except PackageNotFoundError:
        sys.exit(1)
PY
}

if satisfied; then
    echo "setup-python: $venv already has $(grep -v '^#' "$req" | grep . | paste -sd ' ')"
    echo "$vpy"
    exit 0
fi

# A venv whose python does not run (moved, or its interpreter removed) is rebuilt.
if [ -e "$venv" ] && ! "$vpy" -c '' >/dev/null 2>&1; then
    echo "setup-python: $venv is broken; recreating it"
    rm -rf "$venv"
fi

if [ ! -x "$vpy" ]; then
    echo "setup-python: creating $venv with $("$python" -V 2>&1) ($(command -v "$python"))"
    if ! "$python" -m venv "$venv" 2>/dev/null; then
        echo "setup-python: 'python -m venv' could not seed pip; creating the venv without pip"
        rm -rf "$venv"
        "$python" -m venv --without-pip "$venv" ||
            die "'$python -m venv --without-pip' failed"
    fi
    # Keep the venv out of git.
    printf '*\n' >"$venv/.gitignore"
fi

if "$vpy" -m pip --version >/dev/null 2>&1; then
    pip=("$vpy" -m pip)
elif "$python" -m pip --version >/dev/null 2>&1; then
    pip=("$python" -m pip --python "$vpy")
else
    die "no pip: neither $vpy nor $python has the pip module"
fi

"${pip[@]}" install --disable-pip-version-check --only-binary=:all: -r "$req"

satisfied || die "the requirements are still not satisfied in $venv after pip install"
"$vpy" -c 'import numpy, pydelatin, distributed, bokeh, quantized_mesh_tile' ||
    die "importing numpy, pydelatin, distributed, bokeh and quantized_mesh_tile failed in $venv"
echo "setup-python: ready"
echo "$vpy"
