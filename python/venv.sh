#!/usr/bin/env bash
# A venv for the Python tests under target/: `python/venv.sh NAME REQS`
# makes target/NAME/ (if missing, or made in another folder) and installs
# the pinned requirements file REQS into it (again only when that file
# changed). runs/tests/it/python.rs
# calls it for target/pyenv (python/requirements-test.txt: the current
# Gymnasium) and target/pyenv-gym029 (python/requirements-gym029.txt:
# Gymnasium 0.29, which `imitation` 1.0.1 pins); .ci/run calls it first.
set -euo pipefail
cd "$(dirname "$0")/.."
name=${1:?usage: python/venv.sh NAME REQUIREMENTS}
reqs=${2:?usage: python/venv.sh NAME REQUIREMENTS}
venv=target/$name
# A venv's scripts name the folder it was made in: one made elsewhere (a
# checkout moved, a target/ copied) starts nothing, so it is made again.
here="$(pwd)/$venv"
if [ -d "$venv" ] && [ "$(cat "$venv/.hypodagger-location" 2>/dev/null)" != "$here" ]; then
  rm -rf "$venv"
fi
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  echo "$here" > "$venv/.hypodagger-location"
fi
if ! cmp -s "$reqs" "$venv/.hypodagger-requirements"; then
  "$venv/bin/python" -m pip install -q -r "$reqs"
  cp "$reqs" "$venv/.hypodagger-requirements"
fi
