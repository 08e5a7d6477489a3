#!/usr/bin/env bash
# Installs what radiance needs: a libLLVM >= 16 for Dr.Jit's CPU backend, then a venv with the package.
set -euo pipefail
PYTHON=${1:-python3}
VENV=${2:-.venv}

have_llvm() {  # any libLLVM-N.so with N >= 16 where Dr.Jit looks
  ls /usr/lib/*-linux-gnu/libLLVM-*.so* /usr/lib/llvm-*/lib/libLLVM*.so* 2>/dev/null \
    | grep -oE 'libLLVM-?[0-9]+' | grep -oE '[0-9]+$' | awk '$1 >= 16 {found=1} END {exit !found}'
}

if ! have_llvm; then
  echo "setup: installing libllvm19 (Dr.Jit needs libLLVM >= 16; Debian 12's LLVM 15 crashes it)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq libllvm19
fi

"$PYTHON" -m venv "$VENV"
"$VENV/bin/pip" install -q --upgrade pip
"$VENV/bin/pip" install -q -e '.[test]'
echo "setup: done ($("$VENV/bin/radiance" info | tr '\n' ' '))"
