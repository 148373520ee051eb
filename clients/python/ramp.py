"""Observe a live ramp deployment from Python with the official iceoryx2 package and ctypes.

The four streams of the loop (samples, commands, telemetry, truth) as plain objects. The layouts
are those of `docs/wire.md` / `protocol/include/ramp.h` (`ramp::Telemetry/v3`, version 1 of the others); the type names
are the versioned ones the Rust side registers (`ramp::Sample/v1`, ...), so iceoryx2 checks them
when a service is opened. This module only subscribes: it never publishes anything the loop
reads, and its node is not a member of the loop (`monitor run` does not count it as "in use").

    import ramp
    with ramp.Observer("ramp") as obs:
        for stream, msg in obs.poll():
            ...

The deployment's iceoryx2 domain (its private root directory and prefix) is read from the file
every process of the deployment writes: `<home>/<deployment>/iceoryx2.toml`, with home
`$RAMP_RUNTIME_DIR`, else `$XDG_RUNTIME_DIR/ramp`, else `/tmp/ramp-<uid>` (as `monitor paths`
prints).
"""

import ctypes
import os
from dataclasses import dataclass, field
from typing import Iterator, List, Optional, Tuple

import iceoryx2 as iox2

MAX_JOINTS = 8
MAT = MAX_JOINTS * MAX_JOINTS
F64 = ctypes.c_double
U64 = ctypes.c_uint64
U32 = ctypes.c_uint32


class Sample(ctypes.Structure):
    _fields_ = [
        ("k", U64), ("t_k_ns", U64), ("publish_ns", U64), ("n", U32), ("flags", U32),
        ("q", F64 * MAX_JOINTS), ("qd", F64 * MAX_JOINTS), ("tau", F64 * MAX_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "ramp::Sample/v1"


class Command(ctypes.Structure):
    _fields_ = [
        ("k", U64), ("recv_ns", U64), ("compute_ns", U64), ("send_ns", U64), ("n", U32),
        ("flags", U32), ("tau", F64 * MAX_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "ramp::Command/v1"


class Telemetry(ctypes.Structure):
    _fields_ = [
        ("k", U64), ("t_k_ns", U64), ("recv_ns", U64), ("interarrival_ns", U64),
        ("estimate_ns", U64), ("cycle_ns", U64), ("n", U32), ("flags", U32), ("lost", U32),
        ("after_gap", U32), ("q_ref", F64 * MAX_JOINTS), ("qd_ref", F64 * MAX_JOINTS),
        ("qdd_ref", F64 * MAX_JOINTS), ("e", F64 * MAX_JOINTS), ("tau", F64 * MAX_JOINTS),
        ("m_bar", F64 * MAT), ("n_bar", F64 * MAX_JOINTS), ("cond", F64), ("residual", F64),
        ("m_rank", U32), ("reserved", U32),
    ]

    @staticmethod
    def type_name() -> str:
        return "ramp::Telemetry/v3"


class Truth(ctypes.Structure):
    _fields_ = [
        ("k", U64), ("t_k_ns", U64), ("wake_ns", U64), ("publish_ns", U64),
        ("cmd_arrival_ns", U64), ("applied_ns", U64), ("epoch", U64), ("misses", U64),
        ("n", U32), ("flags", U32), ("q", F64 * MAX_JOINTS), ("qd", F64 * MAX_JOINTS),
        ("tau", F64 * MAX_JOINTS), ("m", F64 * MAT), ("n_vec", F64 * MAX_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "ramp::Truth/v1"


# Sizes of docs/wire.md: a mismatch means this module and the protocol disagree.
for _t, _size in ((Sample, 224), (Command, 104), (Telemetry, 984), (Truth, 840)):
    assert ctypes.sizeof(_t) == _size, f"{_t.__name__}: {ctypes.sizeof(_t)} bytes, wire says {_size}"

STREAMS = (("samples", Sample), ("commands", Command), ("telemetry", Telemetry), ("truth", Truth))


def home() -> str:
    """Where deployments live, as the Rust side decides it (transport::deployment::home_path)."""
    if os.environ.get("RAMP_RUNTIME_DIR"):
        return os.environ["RAMP_RUNTIME_DIR"]
    if os.environ.get("XDG_RUNTIME_DIR"):
        return os.path.join(os.environ["XDG_RUNTIME_DIR"], "ramp")
    return f"/tmp/ramp-{os.getuid()}"


def config_path(deployment: str) -> str:
    return os.path.join(home(), deployment, "iceoryx2.toml")


def _plain(msg: ctypes.Structure) -> dict:
    """A message as a dict with only the n joints in use (matrices n×n, row-major lists)."""
    n = min(int(msg.n), MAX_JOINTS)
    out = {}
    for name, ctype in msg._fields_:
        if name.startswith("_"):
            continue
        v = getattr(msg, name)
        if hasattr(ctype, "_length_"):
            if ctype._length_ == MAT:
                v = [[v[i * MAX_JOINTS + j] for j in range(n)] for i in range(n)]
            else:
                v = list(v[:n])
        out[name] = v
    return out


@dataclass
class StreamStats:
    """k bookkeeping of one stream as received."""
    count: int = 0
    first_k: Optional[int] = None
    last_k: Optional[int] = None
    gaps: int = 0
    lost: int = 0

    def see(self, k: int) -> None:
        if self.last_k is not None and k > self.last_k + 1:
            self.gaps += 1
            self.lost += k - self.last_k - 1
        if self.first_k is None:
            self.first_k = k
        self.last_k = k
        self.count += 1


class Observer:
    """Subscribes to a deployment's four streams (a second of buffer each)."""

    def __init__(self, deployment: str, buffer_size: int = 1024, node_name: str = "py-observer"):
        path = config_path(deployment)
        if not os.path.exists(path):
            raise FileNotFoundError(
                f"{path}: no deployment {deployment!r} here (start its plant or `monitor run` first)")
        self.deployment = deployment
        config = iox2.config.from_file(iox2.FilePath.new(path))
        self.node = (iox2.NodeBuilder.new().name(iox2.NodeName.new(node_name))
                     .config(config).create(iox2.ServiceType.Ipc))
        self.subs: List[Tuple[str, object]] = []
        self.stats = {name: StreamStats() for name, _ in STREAMS}
        for name, t in STREAMS:
            svc = (self.node.service_builder(iox2.ServiceName.new(f"ramp/{deployment}/{name}"))
                   .publish_subscribe(t).open())
            self.subs.append((name, svc.subscriber_builder().buffer_size(buffer_size).create()))

    def poll(self) -> Iterator[Tuple[str, dict]]:
        """Every message received since the last poll, stream by stream, in k order within each."""
        for name, sub in self.subs:
            while True:
                s = sub.receive()
                if s is None:
                    break
                msg = _plain(s.payload().contents)
                self.stats[name].see(int(msg["k"]))
                yield name, msg

    def close(self) -> None:
        self.subs.clear()
        self.node = None

    def __enter__(self) -> "Observer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
