#!/usr/bin/env bash
# Set up everything on a fresh machine: a virtual environment in .venv with the CPU build of
# torch 2.13.0 (installed first, so nothing pulls a CUDA build) and this project with its dev,
# bench, bluesky and peers extras, every package at the version constraints.txt pins (the
# versions the tests passed with; refresh: docs/deploy.md#pinned-versions). Safe to run
# again: it installs what is missing and moves any package that drifted back to its pin.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
  echo "setup: Python 3.11 or newer is needed ($PYTHON is $("$PYTHON" --version 2>&1))" >&2
  exit 1
fi
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
export PIP_DISABLE_PIP_VERSION_CHECK=1
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -c constraints.txt "torch==2.13.0"
.venv/bin/python -m pip install --quiet -c constraints.txt -e ".[dev,bench,bluesky,peers]"
# acs-dis's opendis pins numpy<2 in its metadata but runs on numpy 2 (docs/dis.md): no deps.
.venv/bin/python -m pip install --quiet --no-deps "opendis==1.0"
# Rerun's analytics are off for everything started from this checkout.
.venv/bin/python -m rerun analytics disable >/dev/null 2>&1 || true
echo "setup: ready (.venv)"
