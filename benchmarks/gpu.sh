#!/bin/bash
# Issue 17's GPU figures in one command, for a session lent a GPU machine (device tool):
# the dam break's whole step at 1M and 2M particles (both integrators, f32) and the
# paper's case at `paper` resolution with air, release -> 0.40 s.  About 5 minutes on an
# H100 by estimate (Taichi's CUDA compilation included); never run by the tests.
#
#   OUT=/path COMMIT=abc1234 bash benchmarks/gpu.sh   # on the GPU machine (ARCH=cuda)
#   ARCH=cpu SIZES=5000 RESOLUTION=coarse T_END=0.345 OUT=/tmp/g bash benchmarks/gpu.sh
#                                                  # the same script as a dry run here
#
# PY: the Python to run (default .venv/bin/python where it exists and is executable, else
# python3).  ARCH=cuda without nvidia-smi stops at once (exit 2).  machine.txt's first line
# names the commit: from git, else from COMMIT (the device copy has no .git), else unknown.
#
# Taichi is not on the GPU machine's image: carry its wheel (device README, "a Python
# package missing there"; taichi 1.7.4 for CPython 3.12, manylinux2014_x86_64, and
# dill, colorama, rich) in .whl/ and install it with
# `pip install --no-index --no-deps --target /tmp/site .whl/*.whl` first.
# Figures go to docs/performance.md with the card's name (nvidia-smi -L below).
set -euo pipefail     # a failed benchmark fails the script (not hidden by tee)
cd "$(dirname "$0")/.."
# the package from this checkout, and carried wheels from /tmp/site, whatever is installed
export PYTHONPATH="$PWD:/tmp/site${PYTHONPATH:+:$PYTHONPATH}"
ARCH=${ARCH:-cuda}
SIZES=${SIZES:-1000000 2000000}
RESOLUTION=${RESOLUTION:-paper}
T_END=${T_END:-0.40}
OUT=${OUT:-out/gpu}
# this checkout's venv where there is one (the dry run here), else python3 (the GPU machine)
if [ -z "${PY:-}" ]; then
    if [ -x .venv/bin/python ]; then PY=.venv/bin/python; else PY=python3; fi
fi
# the commit measured: git where this is a checkout, else COMMIT (the device copy has no
# .git: COMMIT=$(git rev-parse --short HEAD) on the command line), else unknown
if COMMIT_FOUND=$(git rev-parse --short HEAD 2>/dev/null); then
    COMMIT_FROM="from git rev-parse"
elif [ -n "${COMMIT:-}" ]; then
    COMMIT_FOUND=$COMMIT COMMIT_FROM="from the COMMIT environment variable"
else
    COMMIT_FOUND=unknown COMMIT_FROM="no .git and no COMMIT environment variable"
fi
if [ "$ARCH" = cuda ] && ! command -v nvidia-smi >/dev/null 2>&1; then
    echo "gpu.sh: ARCH=cuda but there is no nvidia-smi on this machine (no NVIDIA GPU or" \
         "driver): nothing measured; ARCH=cpu for the dry run" >&2
    exit 2
fi
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1 ENABLE_TAICHI_HEADER_PRINT=0
{
    echo "# benchmarks/gpu.sh: commit $COMMIT_FOUND ($COMMIT_FROM), ARCH=$ARCH," \
         "python $PY ($("$PY" -c 'import platform; print(platform.python_version())'))"
    if [ "$ARCH" = cuda ]; then nvidia-smi -L; else nvidia-smi -L 2>/dev/null || echo "no nvidia-smi"; fi
} | tee "$OUT/machine.txt"
# shellcheck disable=SC2086  # SIZES is a list
"$PY" benchmarks/bench.py --arch "$ARCH" --sizes $SIZES --steps 100 --warm 10 \
    --precisions f32 --integrators symplectic predictor_corrector 2>&1 | tee "$OUT/bench.txt"
"$PY" benchmarks/oger2005.py --arch "$ARCH" --resolution "$RESOLUTION" --air yes \
    --t-end "$T_END" 2>&1 | tee "$OUT/oger2005.txt"
