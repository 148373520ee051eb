#!/usr/bin/env bash
# Makes clients/python/.venv with the official iceoryx2 Python package (the version of the Rust
# side), which the Python client and its end-to-end tests use.
set -euo pipefail
cd "$(dirname "$0")"
if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c 'import ensurepip' 2>/dev/null; then
  echo "python3 with venv is needed (Debian: apt-get install python3-venv)" >&2
  exit 1
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -c 'import iceoryx2' 2>/dev/null || .venv/bin/pip install -q 'iceoryx2==0.10.0'
.venv/bin/python -c 'import iceoryx2; print("iceoryx2 for Python ready in", __import__("sys").prefix)'
