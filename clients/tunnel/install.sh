#!/bin/sh
# Builds iceoryx2's zenoh tunnel (crate iceoryx2-integrations-zenoh-link-tunnel-cli 0.10.0, from
# crates.io) once into $RAMP_TUNNEL_ROOT (default ~/.cache/ramp/tunnel) and keeps it there; the
# two-domain test and `ramp-tunnel` find it at $RAMP_TUNNEL_ROOT/bin/iox2-link-tunnel-zenoh.
# The first build takes 6–11 minutes on 2 cores.
set -eu
root=${RAMP_TUNNEL_ROOT:-$HOME/.cache/ramp/tunnel}
bin=$root/bin/iox2-link-tunnel-zenoh
if [ -x "$bin" ] && "$bin" --version 2>/dev/null | grep -q ' 0\.10\.'; then
  echo "$bin"
  exit 0
fi
cargo install iceoryx2-integrations-zenoh-link-tunnel-cli --version 0.10.0 --root "$root" >&2
echo "$bin"
