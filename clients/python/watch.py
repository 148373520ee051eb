#!/usr/bin/env python3
"""Watch a live ramp deployment: counts, gaps and the latest tracking error, from Python.

    python3 clients/python/watch.py --deployment ramp --duration 5          # live summary
    python3 clients/python/watch.py --deployment ramp --duration 5 --json   # one JSON line at the end

The JSON line: {"samples": N, "telemetry": M, "commands": C, "truth": T, "first_k": a,
"last_k": b, "gaps": G, "lost": L}, counted on the sample stream (first_k, last_k, gaps, lost).
`--dump FILE` also writes one JSON line per truth and telemetry message (k, q or q_ref, tau) for
comparison with a run's signals.csv. It only subscribes; it ends after --duration seconds, or
when the plant's last cycle (END_OF_RUN) has been seen and the streams are quiet.
"""

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ramp  # noqa: E402

END_OF_RUN = 1 << 4


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--deployment", default="ramp")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds to watch")
    ap.add_argument("--json", action="store_true", help="print one JSON line at the end")
    ap.add_argument("--dump", help="write truth and telemetry messages as JSON lines here")
    ap.add_argument("--wait", type=float, default=10.0,
                    help="seconds to wait for the deployment to appear")
    a = ap.parse_args()

    until = time.monotonic() + a.wait
    while True:
        try:
            obs = ramp.Observer(a.deployment)
            break
        except Exception as e:  # the deployment or its services are not there yet
            if time.monotonic() > until:
                print(f"watch: {e}", file=sys.stderr)
                return 2
            time.sleep(0.05)
    dump = open(a.dump, "w") if a.dump else None
    end = time.monotonic() + a.duration
    last_print = 0.0
    latest_e = None
    ended_at = None
    with obs:
        while time.monotonic() < end:
            got = 0
            for stream, m in obs.poll():
                got += 1
                if stream == "telemetry":
                    latest_e = m["e"]
                if stream == "truth" and m["flags"] & END_OF_RUN:
                    ended_at = time.monotonic()
                if dump and stream in ("truth", "telemetry"):
                    row = {"stream": stream, "k": m["k"], "tau": m["tau"]}
                    row["q" if stream == "truth" else "q_ref"] = m["q"] if stream == "truth" else m["q_ref"]
                    dump.write(json.dumps(row) + "\n")
            if ended_at is not None and got == 0 and time.monotonic() - ended_at > 0.1:
                break
            if not a.json and time.monotonic() - last_print > 0.5:
                last_print = time.monotonic()
                s = obs.stats["samples"]
                e = "-" if latest_e is None else " ".join(f"{x:+.4f}" for x in latest_e)
                print(f"samples {s.count} (k {s.first_k}..{s.last_k}, {s.gaps} gaps)  "
                      f"telemetry {obs.stats['telemetry'].count}  e = [{e}] rad", flush=True)
            time.sleep(0.005)
    if dump:
        dump.close()
    s = obs.stats["samples"]
    out = {
        "samples": s.count, "telemetry": obs.stats["telemetry"].count,
        "commands": obs.stats["commands"].count, "truth": obs.stats["truth"].count,
        "first_k": s.first_k, "last_k": s.last_k, "gaps": s.gaps, "lost": s.lost,
    }
    print(json.dumps(out) if a.json else f"done: {out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
