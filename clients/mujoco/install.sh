#!/usr/bin/env bash
# MuJoCo for the plant's `engine = "mujoco"`: the official `mujoco` wheel from the Python registry
# ships libmujoco.so; this takes that library (and nothing else) out of the wheel into
# ~/.cache/ramp/mujoco-$VERSION/lib, with the `libmujoco.so` link the Rust binding links against,
# and points the repository's `.mujoco` at it (`.cargo/config.toml` sets MUJOCO_DYNAMIC_LINK_DIR
# to `.mujoco/lib`). Then `cargo build --release --features mujoco` builds the engine in.
#
# The version is the one the Rust binding (mujoco-rs 7.0.0+mj-3.17.0) was generated for.
set -euo pipefail
VERSION=3.17.0
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
cache="${RAMP_CACHE:-$HOME/.cache/ramp}/mujoco-$VERSION"
lib="$cache/lib"

if [[ ! -f "$lib/libmujoco.so.$VERSION" ]]; then
  # pip: the Python client's venv's (clients/python/setup.sh), else the system's.
  py=python3
  [[ -x "$repo/clients/python/.venv/bin/python" ]] && py="$repo/clients/python/.venv/bin/python"
  "$py" -m pip --version >/dev/null 2>&1 || { echo "install.sh: pip is needed to fetch the mujoco wheel (run clients/python/setup.sh first, or install python3-pip)" >&2; exit 1; }
  tmp="$(mktemp -d)"
  trap 'rm -rf "$tmp"' EXIT
  # The manylinux wheel for this machine's Python; --no-deps: the library needs nothing else.
  "$py" -m pip download --quiet --no-deps --only-binary=:all: "mujoco==$VERSION" -d "$tmp"
  whl="$(ls "$tmp"/mujoco-"$VERSION"-*.whl)"
  mkdir -p "$lib"
  "$py" - "$whl" "$lib" "$VERSION" <<'PY'
import sys, zipfile, os
whl, lib, version = sys.argv[1:]
name = f"mujoco/libmujoco.so.{version}"
with zipfile.ZipFile(whl) as z:
    data = z.read(name)
tmp = os.path.join(lib, f".libmujoco.so.{version}.part")
with open(tmp, "wb") as f:
    f.write(data)
os.chmod(tmp, 0o755)
os.replace(tmp, os.path.join(lib, f"libmujoco.so.{version}"))
PY
fi
ln -sfn "libmujoco.so.$VERSION" "$lib/libmujoco.so"
ln -sfn "$cache" "$repo/.mujoco"
echo "mujoco $VERSION: $lib/libmujoco.so.$VERSION (linked from $repo/.mujoco)"
