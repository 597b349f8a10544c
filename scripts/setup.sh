#!/usr/bin/env bash
# Set up .venv for locbench: system libraries open3d needs, the CPU build of torch, then
# locbench itself (editable) with its test extras. Safe to run again; it only adds what is missing.
#
# Elsewhere than this project's machines, point pip at PyTorch's CPU wheels so that no multi-GB
# CUDA build is pulled:  LOCBENCH_TORCH_INDEX=https://download.pytorch.org/whl/cpu bash scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3.11}

# open3d imports libusb, libGL/EGL, X11 and libgomp at load time (Debian/Ubuntu package names).
if command -v apt-get >/dev/null 2>&1 && ! ldconfig -p | grep -q 'libusb-1.0.so.0'; then
    SUDO=""
    [ "$(id -u)" = 0 ] || SUDO=sudo
    $SUDO apt-get update -qq
    $SUDO apt-get install -y -qq libusb-1.0-0 libgl1 libegl1 libx11-6 libgomp1 >/dev/null
fi

[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
PIP=".venv/bin/python -m pip"
# torch first, pinned to its CPU build; the range in pyproject.toml then installs nothing more.
if ! .venv/bin/python -c 'import torch' >/dev/null 2>&1; then
    $PIP install -q "torch==2.13.0" ${LOCBENCH_TORCH_INDEX:+--index-url "$LOCBENCH_TORCH_INDEX"}
fi
$PIP install -q -e ".[dev]"
.venv/bin/python - <<'PY'
import torch
if torch.version.cuda:
    print(f"note: torch {torch.__version__} is a CUDA build; a CPU build is enough for locbench on a CPU")
PY
echo "locbench is set up in .venv ($(.venv/bin/locbench --version 2>/dev/null || echo locbench))"
