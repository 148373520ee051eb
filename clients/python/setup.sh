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
# The pins, checked on every run: an existing venv with another version of any of them is
# brought to the pin (pip's own check: `pip install` of a satisfied pin does nothing).
pins=('iceoryx2==0.10.0' 'pin==4.1.0' 'mcap==1.6.0' 'mcap-protobuf-support==0.6.0' 'websockets==17.4' 'protobuf==7.37.0')
if ! .venv/bin/python - "${pins[@]}" <<'PY' 2>/dev/null
import sys
from importlib.metadata import version
for p in sys.argv[1:]:
    name, want = p.split("==")
    if version(name) != want:
        sys.exit(1)
PY
then
  .venv/bin/pip install -q "${pins[@]}"
fi
.venv/bin/python -c 'import iceoryx2, pinocchio; print("iceoryx2", "and pinocchio", pinocchio.__version__, "for Python ready in", __import__("sys").prefix)'
