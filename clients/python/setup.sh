#!/usr/bin/env bash
# Makes clients/python/.venv with the official iceoryx2 Python package (the version of the Rust
# side), which the Python client and its end-to-end tests use, and Pinocchio (`pin`), the
# independent rigid-body library the test suite checks the simulated chains against
# (pin_reference.py; test-only, about 400 MB installed), and the standard readers of the
# recording and the live view: mcap + mcap-protobuf-support (read_recording.py), websockets +
# protobuf (foxglove_view.py).
set -euo pipefail
cd "$(dirname "$0")"
if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c 'import ensurepip' 2>/dev/null; then
  echo "python3 with venv is needed (Debian: apt-get install python3-venv)" >&2
  exit 1
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -c 'import iceoryx2' 2>/dev/null || .venv/bin/pip install -q 'iceoryx2==0.10.0'
.venv/bin/python -c 'import pinocchio' 2>/dev/null || .venv/bin/pip install -q 'pin==4.1.0'
.venv/bin/python -c 'import mcap, mcap_protobuf, websockets, google.protobuf' 2>/dev/null \
  || .venv/bin/pip install -q 'mcap==1.6.0' 'mcap-protobuf-support==0.6.0' 'websockets==17.4' 'protobuf==7.37.0'
.venv/bin/python -c 'import iceoryx2, pinocchio; print("iceoryx2", "and pinocchio", pinocchio.__version__, "for Python ready in", __import__("sys").prefix)'
