#!/usr/bin/env bash
# Installs what mi_quadspot needs on Debian 12 / Python 3.11, once: libLLVM >= 16, a venv, the package.
# Idempotent and quiet when everything is already there.  Sourced or run by demo.sh and test.sh.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else
    echo "setup: need root (or sudo) to run: $*" >&2; exit 1; fi; }
apt_updated=0
apt_install() {
    [ "$apt_updated" = 1 ] || { as_root apt-get update -qq; apt_updated=1; }
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}

# Dr.Jit's llvm_* variants abort the process with libLLVM 15 (Debian 12's default): bring 16+.
find_llvm() { ldconfig -p 2>/dev/null | grep -oE '/[^ ]*libLLVM(-|\.so\.)(1[6-9]|[2-9][0-9])[^ ]*' | sort -V | tail -n 1; }
if [ -z "$(find_llvm)" ]; then
    echo "setup: installing libllvm19 (Dr.Jit needs libLLVM 16 or newer)" >&2
    apt_install libllvm19
fi

# quadspot live's browser test (tests/live) drives Debian's own Chromium with its chromedriver
# (Selenium is given both paths: nothing is downloaded).
if [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; then
    echo "setup: installing chromium and chromium-driver (the browser test of quadspot live)" >&2
    apt_install chromium chromium-driver
fi

python="${PYTHON:-python3}"
if ! "$python" -c 'import venv, ensurepip' 2>/dev/null; then
    echo "setup: installing python3-venv" >&2
    apt_install python3-venv
fi
if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv" >&2
    "$python" -m venv .venv
fi
stamp=.venv/.mi_quadspot-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    echo "setup: installing mi_quadspot and its test tools into .venv" >&2
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q -e '.[test]'
    touch "$stamp"
fi
export DRJIT_LIBLLVM_PATH="${DRJIT_LIBLLVM_PATH:-$(find_llvm)}"
