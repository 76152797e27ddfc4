#!/usr/bin/env bash
# One set-up step for a fresh machine: Debian packages (as root), a project venv, and holdsite
# built and installed into it with `pip install .`. Safe to run again: it skips what is there.
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
cd "$here"

debs=(libeigen3-dev libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev libode-dev
      ninja-build pkg-config g++ tmux)
missing=()
for p in "${debs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if ((${#missing[@]})); then
  if [ "$(id -u)" != 0 ]; then
    echo "setup: missing Debian packages: ${missing[*]} (run as root, or apt-get install them)" >&2
    exit 1
  fi
  echo "setup: installing ${missing[*]}"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
# Debian's pybind11-dev 2.10 misreads NumPy 2 arrays; never let CMake find it.
if dpkg -s pybind11-dev >/dev/null 2>&1; then
  echo "setup: warning: pybind11-dev is installed; the build uses PyPI's pybind11 from the venv" >&2
fi

py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
.venv/bin/python -m pip install -q "scikit-build-core>=0.10" "pybind11>=2.12" "numpy>=1.26" "matplotlib>=3.7" \
  "tqdm>=4.60" "pytest>=8" "pytest-xdist>=3.5" "hypothesis>=6" "lcm>=1.5" "dask[distributed]>=2024.1"
# No build isolation and a persistent build tree (build/<wheel tag>/, always configured for this
# .venv): a second setup only recompiles what changed. A plain `pip install .` needs neither (it
# builds in a fresh isolated environment and a temporary tree) but compiles everything each time.
.venv/bin/python -m pip install -q --no-build-isolation --no-deps -C build-dir='build/{wheel_tag}' .
echo "setup: holdsite $(.venv/bin/python -c 'import holdsite; print(holdsite.__version__)') installed in .venv"
