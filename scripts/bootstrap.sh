#!/usr/bin/env bash
# Idempotent set-up shared by scripts/demo and scripts/test:
#   1. the system OSMesa library (Debian/Ubuntu package libosmesa6), via apt-get when we are root;
#   2. a virtualenv in .venv with the pinned dependencies of requirements.lock (every file checked
#      against the lock's sha256 hashes) and camloop itself, editable, built with the locked setuptools.
# Sourced, not executed: it leaves PYOPENGL_PLATFORM=osmesa and CAMLOOP_PY set for the caller.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"

have_osmesa() {
    ldconfig -p 2>/dev/null | grep -q 'libOSMesa\.so' && return 0
    dpkg -s libosmesa6 >/dev/null 2>&1 && return 0
    return 1
}

if ! have_osmesa; then
    if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
        echo "camloop setup: installing the system package libosmesa6 (OSMesa, CPU OpenGL) with apt-get" >&2
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq >/dev/null
        apt-get install -y -qq libosmesa6 >/dev/null
    else
        echo "camloop setup: the system library OSMesa is missing; install the Debian/Ubuntu package libosmesa6 (sudo apt-get install libosmesa6) and run this again" >&2
        exit 1
    fi
fi

pick_python() {
    for py in "${PYTHON:-}" python3 python3.13 python3.12 python3.11; do
        [ -n "$py" ] || continue
        command -v "$py" >/dev/null 2>&1 || continue
        if "$py" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' 2>/dev/null; then
            echo "$py"; return 0
        fi
    done
    return 1
}

STAMP="$VENV/.camloop-installed"
WANT="$(cat "$ROOT/requirements.lock" "$ROOT/pyproject.toml" | sha256sum | cut -d' ' -f1)"
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$STAMP" 2>/dev/null)" != "$WANT" ]; then
    PY="$(pick_python)" || { echo "camloop setup: Python 3.11 or newer is needed (python3 --version)" >&2; exit 1; }
    if [ ! -x "$VENV/bin/python" ]; then
        "$PY" -m venv "$VENV" || { echo "camloop setup: '$PY -m venv' failed; install the Debian/Ubuntu package python3-venv" >&2; exit 1; }
    fi
    echo "camloop setup: installing pinned dependencies into .venv (first run only)" >&2
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check --require-hashes -r "$ROOT/requirements.lock" \
        || { echo "camloop setup: pip could not install requirements.lock (hashes checked)" >&2; exit 1; }
    # No build isolation: the build backend is the locked setuptools just installed, nothing unpinned.
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e "$ROOT" \
        || { echo "camloop setup: pip could not install camloop itself" >&2; exit 1; }
    echo "$WANT" > "$STAMP"
fi

export PYOPENGL_PLATFORM=osmesa
export CAMLOOP_PY="$VENV/bin/python"
