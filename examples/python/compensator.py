#!/usr/bin/env python3
"""A drop-in compensator for the selforg pipeline, written against the documented protocol only.

It speaks to the other processes through iceoryx2's Python package (PyPI ``iceoryx2==0.10.0``) with ctypes
payloads carrying the Rust type names and layouts (``protocol/src/payloads.rs``, ``docs/protocol.md``) and
does what ``compensator run`` does (``compensator/src/process.rs``, ``compensator/src/compensate.rs``):

- subscribes ``selforg/raw`` (woken per sample on ``selforg/raw/event``) and ``selforg/estimate`` (history 1,
  woken on ``selforg/estimate/event``), publishes ``selforg/nav`` with the Rust side's service settings,
  notifies ``selforg/nav/event`` after every delivered sample and ``selforg/nav/batch`` every 128 samples or
  before a sample would wait un-notified for more than 5 ms;
- for every raw sample: nav = INS indication - predicted INS error of the compensation in force, with its
  sigma = sqrt(a P a^T) (a: the INS part of the row of A at t - t_c, P: the compensation covariance);
- a sample gets the compensation of the latest cycle that ended at or before its time (``Compensations``); in an
  as-fast run (speed 0) a sample of cycle j + 1 waits (<= 2 s) for the estimate of cycle j (``estimate_due``);
- rejects raw samples with a non-finite time or INS indication, or not after the last accepted one;
- degraded: no compensation yet, a compensation two cycles old, or the estimate's ``meters_degraded``;
- the attach handshake of ``nav`` (sender side, exact) and of ``raw`` (receiver side: see ``RawInput``);
- ``DIR/status/compensator.json`` at its first publication, ``DIR/status/compensator.beat`` (the heartbeat of
  ``runtime::heartbeat``) from its main loop, ``DIR/stats/compensator.json`` every second and at the end;
  SIGINT/SIGTERM stop it cleanly (exit 0); exit 1 on a runtime failure, 2 on a configuration error.

Not done here (the Rust compensator does it): the upstream liveness watch (estimator or supervisor down ->
nav flagged degraded) and the latency histograms ``DIR/latency/raw_to_compensator.hdr`` and
``estimate_to_compensator.hdr`` (the recorder's summary simply lists the hops whose files exist).

Usage: ``compensator.py [run] [--prefix P] [--run-dir DIR] [--scenario FILE] [--busy-poll]``; the options
default to ``SELFORG_PREFIX``, ``SELFORG_RUN_DIR``, ``SELFORG_SCENARIO`` as in every Rust process.
"""

import argparse
import collections
import ctypes
import json
import math
import os
import resource
import signal
import sys
import time

PROCESS = "compensator"

EXIT_OK, EXIT_FAILURE, EXIT_CONFIG = 0, 1, 2


def monotonic_ns():
    """CLOCK_MONOTONIC [ns], the clock of every stamp."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def utc_now():
    """UTC wall time as ISO 8601 with milliseconds (``runtime::log::utc_now``)."""
    now_ns = time.time_ns()
    secs, ms = divmod(now_ns // 1_000_000, 1000)
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(secs)) + f".{ms:03d}Z"


def log(message):
    """One log line on stderr (the launcher sends it to DIR/logs/compensator.log)."""
    print(f"{utc_now()} {PROCESS}: {message}", file=sys.stderr, flush=True)


class ConfigError(Exception):
    """A usage or configuration error: exit code 2, never worth a restart."""


STARTED_MONO_NS = monotonic_ns()
STARTED_UTC = utc_now()
STOP = False


def _request_stop(signum, _frame):
    global STOP
    STOP = True


# Until the first WaitSet wait installs iceoryx2's own handler (which then reports the request through the
# wait's result), these turn SIGINT/SIGTERM into a stop request instead of an exception.
signal.signal(signal.SIGINT, _request_stop)
signal.signal(signal.SIGTERM, _request_stop)


def import_iceoryx2():
    """The iceoryx2 package; without it, re-executes under the repository's ``.venv`` if that has it."""
    try:
        import iceoryx2  # noqa: PLC0415

        return iceoryx2
    except ImportError as error:
        repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        venv_python = os.path.join(repo, ".venv", "bin", "python3")
        if os.path.exists(venv_python) and not os.environ.get("SELFORG_PY_REEXEC"):
            os.environ["SELFORG_PY_REEXEC"] = "1"
            os.execv(venv_python, [venv_python, os.path.abspath(__file__), *sys.argv[1:]])
        raise ConfigError(
            f"the Python package iceoryx2 is not installed for {sys.executable} ({error}): "
            f"pip install iceoryx2==0.10.0, or create {os.path.join(repo, '.venv')} as .ci/run does"
        ) from error


# ---------------------------------------------------------------------------------------------------------
# Payloads: the same type names, sizes, field offsets and alignment (8) as protocol/src/payloads.rs.

U8, U64, F64, I32, U32 = ctypes.c_uint8, ctypes.c_uint64, ctypes.c_double, ctypes.c_int32, ctypes.c_uint32
PARAM_COUNT = 8


class RawSample(ctypes.Structure):
    """``selforg.RawSample.v1``, 120 bytes."""

    _fields_ = [
        ("seq", U64),
        ("t_s", F64),
        ("ins_velocity_mps", F64),
        ("ins_angle_rad", F64),
        ("ins_position_m", F64),
        ("meter_velocity_mps", F64),
        ("meter_angle_rad", F64),
        ("meter_position_m", F64),
        ("sigma_velocity_mps", F64),
        ("sigma_angle_rad", F64),
        ("sigma_position_m", F64),
        ("meters_present", U8),
        ("_pad", U8 * 7),
        ("sensor_instance", U64),
        ("origin_ns", U64),
        ("intended_ns", U64),
    ]

    @staticmethod
    def type_name():
        return "selforg.RawSample.v1"


class MeterReport(ctypes.Structure):
    """Part of ``Estimate``, 112 bytes."""

    _fields_ = [
        ("state", U8),
        ("event", U8),
        ("reason", U8),
        ("passing_cycles", U8),
        ("_pad", U8 * 4),
        ("sigma_nominal_si", F64),
        ("sigma_used_si", F64),
        ("sigma_estimated_si", F64),
        ("rows_used", U64),
        ("samples_gated", U64),
        ("samples_seen", U64),
        ("nu", F64),
        ("expected_chi2", F64),
        ("llr_noise", F64),
        ("llr_collapse", F64),
        ("threshold_low", F64),
        ("threshold_high", F64),
        ("last_reading_t_s", F64),
    ]


class Estimate(ctypes.Structure):
    """``selforg.Estimate.v3``, 1856 bytes."""

    _fields_ = [
        ("cycle", U64),
        ("mode", U8),
        ("active_mask", U8),
        ("rank", U8),
        ("n_unobservable", U8),
        ("solve_status", U8),
        ("mode_refused", U8),
        ("prior_reset", U8),
        ("_pad", U8 * 1),
        ("t0_s", F64),
        ("t1_s", F64),
        ("n_measurements", U64),
        ("delta", F64 * PARAM_COUNT),
        ("sigma", F64 * PARAM_COUNT),
        ("covariance", F64 * (PARAM_COUNT * PARAM_COUNT)),
        ("consider_sigma", F64 * PARAM_COUNT),
        ("unobservable", F64 * (2 * PARAM_COUNT)),
        ("residual_chi2", F64),
        ("dof", F64),
        ("compensation_origin_s", F64),
        ("compensation", F64 * PARAM_COUNT),
        ("compensation_covariance", F64 * (PARAM_COUNT * PARAM_COUNT)),
        ("compensation_id", U64),
        ("mode_command_seq", U64),
        ("last_raw_seq", U64),
        ("last_raw_origin_ns", U64),
        ("published_ns", U64),
        ("meters_in_use", U8),
        ("reformed_dropped_mask", U8),
        ("meters_degraded", U8),
        ("_pad_meters", U8 * 5),
        ("meters", MeterReport * 3),
    ]

    @staticmethod
    def type_name():
        return "selforg.Estimate.v3"


class NavSample(ctypes.Structure):
    """``selforg.NavSample.v2``, 104 bytes."""

    _fields_ = [
        ("seq", U64),
        ("t_s", F64),
        ("velocity_mps", F64),
        ("angle_rad", F64),
        ("position_m", F64),
        ("sigma_velocity_mps", F64),
        ("sigma_angle_rad", F64),
        ("sigma_position_m", F64),
        ("compensation_id", U64),
        ("degraded", U8),
        ("meters_mask", U8),
        ("_pad", U8 * 6),
        ("origin_ns", U64),
        ("received_ns", U64),
        ("published_ns", U64),
    ]

    @staticmethod
    def type_name():
        return "selforg.NavSample.v2"


class AttachAck(ctypes.Structure):
    """``selforg.AttachAck.v1``, 32 bytes: 128-bit port ids as [low, high] 64-bit halves."""

    _fields_ = [("subscriber_id", U64 * 2), ("publisher_id", U64 * 2)]

    @staticmethod
    def type_name():
        return "selforg.AttachAck.v1"


def _check_layouts():
    expected = {
        RawSample: (120, {"meters_present": 88, "sensor_instance": 96, "intended_ns": 112}),
        MeterReport: (112, {"sigma_nominal_si": 8, "rows_used": 32, "nu": 56, "last_reading_t_s": 104}),
        Estimate: (
            1856,
            {"t0_s": 16, "covariance": 168, "compensation_origin_s": 888, "compensation": 896,
             "compensation_covariance": 960, "compensation_id": 1472, "published_ns": 1504,
             "meters_in_use": 1512, "meters_degraded": 1514, "meters": 1520},
        ),
        NavSample: (104, {"compensation_id": 64, "degraded": 72, "meters_mask": 73, "origin_ns": 80,
                          "published_ns": 96}),
        AttachAck: (32, {"publisher_id": 16}),
    }
    for cls, (size, offsets) in expected.items():
        assert ctypes.sizeof(cls) == size and ctypes.alignment(cls) == 8, f"{cls.__name__}: size or alignment"
        for field, offset in offsets.items():
            assert getattr(cls, field).offset == offset, f"{cls.__name__}.{field} at {getattr(cls, field).offset}"


_check_layouts()

# ---------------------------------------------------------------------------------------------------------
# The model (model/src: constants.rs, state.rs, measurement.rs, compensation.rs), the same operations in the
# same order, so nav agrees with the Rust compensator's to the last bits.

GRAVITY_MPS2 = 9.80665
EARTH_RADIUS_M = 6.371e6
SCHULER_RADPS = 1.2406707265945297e-3


def one_minus_cos(s, c):
    """1 - cos x from (sin x, cos x) without cancellation: S^2/(1 + C) where C > 0, else 1 - C."""
    return s * s / (1.0 + c) if c > 0.0 else 1.0 - c


def closed_form_state(t_s, f1, eps, f3, f4, f5):
    """(dv, phi, ds)(t) from the constants f1, eps and the origin state (f3, f4, f5) = (dv, phi, ds)(0)."""
    w, r, g = SCHULER_RADPS, EARTH_RADIUS_M, GRAVITY_MPS2
    s, c = math.sin(w * t_s), math.cos(w * t_s)
    omc = one_minus_cos(s, c)
    velocity = f1 * s / w - r * eps * omc + f3 * c - f4 * (g / w) * s
    tilt = f1 * omc / g + eps * s / w + f3 * s / (w * r) + f4 * c
    position = f1 * omc / (w * w) + r * eps * (s / w - t_s) + f3 * s / w - f4 * r * omc + f5
    return velocity, tilt, position


def ins_rows(dt_s):
    """The rows of A (velocity, angle, position) at dt_s after the origin, f6..f8 set to zero (INS part)."""
    w, r, g = SCHULER_RADPS, EARTH_RADIUS_M, GRAVITY_MPS2
    s, c = math.sin(w * dt_s), math.cos(w * dt_s)
    omc = one_minus_cos(s, c)
    velocity = (s / w, -r * omc, c, -(g / w) * s, 0.0, 0.0, 0.0, 0.0)
    angle = (0.0, -dt_s, 0.0, -1.0, 1.0 / r, 0.0, 0.0, 0.0)
    position = (omc / (w * w), r * (s / w - dt_s), s / w, -r * omc, 1.0, 0.0, 0.0, 0.0)
    return velocity, angle, position


def quadratic_sigma(row, cov, n):
    """sqrt(max(a P a^T, 0)), summed over i, j < n in the Rust order (n = 5 when the terms beyond are 0)."""
    variance = 0.0
    for i in range(n):
        ri = row[i]
        base = i * PARAM_COUNT
        for j in range(n):
            variance += ri * cov[base + j] * row[j]
    return math.sqrt(max(variance, 0.0))


class ActiveCompensation:
    """The compensation a nav sample is computed with, from one estimate (``ActiveCompensation``)."""

    __slots__ = ("origin_s", "values", "covariance", "id", "cycle_end_s", "cycle_s", "meters_mask",
                 "meters_degraded", "sigma_terms")

    def __init__(self, e):
        self.origin_s = e.compensation_origin_s
        self.values = tuple(e.compensation)
        self.covariance = tuple(e.compensation_covariance)
        self.id = e.compensation_id
        self.cycle_end_s = e.t1_s
        self.cycle_s = e.t1_s - e.t0_s
        self.meters_mask = e.meters_in_use
        self.meters_degraded = e.meters_degraded != 0
        # The rows are zero beyond f5: the terms there add exactly 0 unless P holds a non-finite number there.
        self.sigma_terms = 5 if all(math.isfinite(v) for v in self.covariance) else PARAM_COUNT

    def is_stale_at(self, t_s):
        """Two cycles past the end of the cycle that produced it: the next estimate is over a cycle overdue."""
        return t_s >= self.cycle_end_s + 2.0 * self.cycle_s


class Compensations:
    """The compensations of the estimates received whose cycles the samples have not reached yet
    (``Compensations``): a sample at t gets the latest one whose cycle ended at or before t."""

    UNKNOWN, UNCOMPENSATED = object(), object()
    KEPT_AHEAD = 64

    def __init__(self):
        self.received = collections.deque()
        self.before_first = Compensations.UNKNOWN

    @property
    def newest(self):
        return self.received[-1] if self.received else None

    def receive(self, nxt, from_history):
        newest = self.newest
        if newest is None:
            self.before_first = Compensations.UNKNOWN if from_history else Compensations.UNCOMPENSATED
            self.received.append(nxt)
        elif nxt.cycle_end_s == newest.cycle_end_s:
            self.received[-1] = nxt
        elif nxt.cycle_end_s > newest.cycle_end_s:
            self.received.append(nxt)
        if len(self.received) > Compensations.KEPT_AHEAD:
            self.received.popleft()
            self.before_first = Compensations.UNKNOWN

    def for_sample(self, t_s):
        in_force = None
        for k in range(len(self.received) - 1, -1, -1):
            a = self.received[k]
            if t_s >= a.cycle_end_s - 1e-9 * a.cycle_s:
                in_force = k
                break
        if in_force is not None:
            for _ in range(in_force):
                self.received.popleft()
            self.before_first = Compensations.UNKNOWN
            return self.received[0]
        if self.before_first is Compensations.UNCOMPENSATED or not self.received:
            return None
        return self.received[0]


def compensate(raw, active, nav):
    """Fills ``nav`` for ``raw`` with ``active`` (None: the INS indication unchanged, flagged degraded)."""
    nav.seq = raw.seq
    t = raw.t_s
    nav.t_s = t
    nav.origin_ns = raw.origin_ns
    if active is None:
        nav.velocity_mps = raw.ins_velocity_mps
        nav.angle_rad = raw.ins_angle_rad
        nav.position_m = raw.ins_position_m
        nav.sigma_velocity_mps = nav.sigma_angle_rad = nav.sigma_position_m = math.inf
        nav.compensation_id = 0
        nav.meters_mask = 0
        nav.degraded = 1
        return
    v = active.values
    ev, et, ep = closed_form_state(t - active.origin_s, v[0], v[1], v[2], v[3], v[4])
    nav.velocity_mps = raw.ins_velocity_mps - ev
    nav.angle_rad = raw.ins_angle_rad - (ep / EARTH_RADIUS_M - et)
    nav.position_m = raw.ins_position_m - ep
    rv, ra, rp = ins_rows(t - active.origin_s)
    cov, n = active.covariance, active.sigma_terms
    nav.sigma_velocity_mps = quadratic_sigma(rv, cov, n)
    nav.sigma_angle_rad = quadratic_sigma(ra, cov, n)
    nav.sigma_position_m = quadratic_sigma(rp, cov, n)
    nav.compensation_id = active.id
    nav.meters_mask = active.meters_mask
    nav.degraded = 1 if (active.is_stale_at(t) or active.meters_degraded) else 0


def estimate_due(raw, active, cycle_s):
    """As-fast runs: the cycle boundary whose estimate the sample must wait for, or None."""
    boundary = math.floor(raw.t_s / cycle_s) * cycle_s
    have = active.cycle_end_s if active is not None else 0.0
    return boundary if (boundary > 0.0 and have < boundary - 1e-9 * cycle_s) else None


def screen(raw, last):
    """Why a raw sample gets no nav sample, (reason, description), or None."""
    seq, t = raw.seq, raw.t_s
    if not math.isfinite(t):
        return "non_finite_time", f"sample seq {seq}: time {t} is not finite"
    ins = (raw.ins_velocity_mps, raw.ins_angle_rad, raw.ins_position_m)
    if not all(math.isfinite(x) for x in ins):
        return "non_finite_ins", f"sample seq {seq} at t = {t} s: INS indication {list(ins)} is not finite"
    if last is not None:
        instance, last_seq, last_t = last
        if instance == raw.sensor_instance and seq <= last_seq:
            return "out_of_order_or_duplicate", f"sample seq {seq} at t = {t} s: not after the last accepted seq {last_seq}"
        if t <= last_t:
            return "out_of_order_or_duplicate", f"sample seq {seq} at t = {t} s: not after the last accepted t = {last_t} s"
    return None


# ---------------------------------------------------------------------------------------------------------
# Files: atomic JSON (runtime::checkpoint), the status file (runtime::status), the stats.


def write_atomic_json(path, value):
    """Temporary file in the same directory, then rename (a reader never sees a torn file)."""
    tmp = f"{os.path.splitext(path)[0]}.tmp.{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(value, f, indent=2)
    os.replace(tmp, path)


class RunDir:
    def __init__(self, root):
        self.root = root

    def create(self):
        for sub in ("pids", "logs", "checkpoints", "latency", "records", "stats"):
            os.makedirs(os.path.join(self.root, sub), exist_ok=True)

    def estimator_status(self):
        return os.path.join(self.root, "checkpoints", "estimator.status.json")

    def stats(self, process):
        return os.path.join(self.root, "stats", f"{process}.json")

    def status(self, process):
        return os.path.join(self.root, "status", f"{process}.json")


class Counters:
    """DIR/stats/compensator.json: the Rust compensator's counters (without the upstream liveness)."""

    def __init__(self):
        self.raw_received = 0
        self.nav_published = 0
        self.nav_degraded = 0
        self.nav_degraded_upstream_down = 0
        self.estimates_received = 0
        self.estimates_out_of_order = 0
        self.raw_gaps = 0
        self.rejected = {}
        self.tick_found_data = 0
        self.max_rss_kib = 0

    def as_dict(self):
        self.max_rss_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return {k: (dict(sorted(v.items())) if isinstance(v, dict) else v) for k, v in vars(self).items()}

    def save(self, run_dir):
        write_atomic_json(run_dir.stats(PROCESS), self.as_dict())


def write_status(run_dir):
    """DIR/status/compensator.json, once per instance, at the first publication; never fails the data path."""
    path = run_dir.status(PROCESS)
    status = {
        "process": PROCESS,
        "pid": os.getpid(),
        "started_mono_ns": STARTED_MONO_NS,
        "started_utc": STARTED_UTC,
        "first_published_mono_ns": monotonic_ns(),
        "first_published_utc": utc_now(),
    }
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        write_atomic_json(path, status)
    except OSError as e:
        log(f"warning: cannot write the status file: {path}: {e}")


class Heartbeat:
    """DIR/status/compensator.beat (runtime/src/heartbeat.rs): 64 bytes rewritten in place with one pwrite at most
    every timeout/4, from the main loop only, so the launcher and the compensator's peers see the loop turn.

    Layout, little-endian: magic b"SOHBEAT1", pid u32 + 4 zero bytes, beats u64 (0 = not beaten yet), last beat
    u64 [ns], timeout u64 [ns] (SELFORG_HEARTBEAT_TIMEOUT_S, default 2 s, >= 0.5 s), period u64 [ns] = timeout / 4,
    start u64 [ns], FNV-1a 64 of bytes 0..56. Stamps are CLOCK_MONOTONIC."""

    MAGIC = b"SOHBEAT1"

    def __init__(self, path):
        value = os.environ.get("SELFORG_HEARTBEAT_TIMEOUT_S")
        timeout_s = 2.0
        if value is not None:
            try:
                timeout_s = float(value.strip())
            except ValueError:
                raise ConfigError(f"SELFORG_HEARTBEAT_TIMEOUT_S='{value}': not a number") from None
            if not (math.isfinite(timeout_s) and timeout_s >= 0.5):
                raise ConfigError(f"SELFORG_HEARTBEAT_TIMEOUT_S='{value}': must be finite and >= 0.5 s")
        self.timeout_ns = int(timeout_s * 1e9)
        self.period_ns = self.timeout_ns // 4
        self.path = path
        os.makedirs(os.path.dirname(path), exist_ok=True)
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.beats = 0
        self.next_due_ns = 0
        self.write_errors = 0
        self.write(0, STARTED_MONO_NS)

    def write(self, beats, at_ns):
        head = self.MAGIC + os.getpid().to_bytes(4, "little") + bytes(4) + b"".join(
            v.to_bytes(8, "little") for v in (beats, at_ns, self.timeout_ns, self.period_ns, STARTED_MONO_NS))
        h = 0xCBF29CE484222325
        for byte in head:
            h = ((h ^ byte) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
        os.pwrite(self.fd, head + h.to_bytes(8, "little"), 0)

    def beat(self):
        now = monotonic_ns()
        if now < self.next_due_ns:
            return
        self.next_due_ns = now + self.period_ns
        self.beats += 1
        try:
            self.write(self.beats, now)
        except OSError as e:
            self.write_errors += 1
            if self.write_errors == 1 or self.write_errors % 1000 == 0:
                log(f"warning: cannot write the heartbeat {self.path} ({self.write_errors} failures): {e}")


HEARTBEAT = None


def beat():
    """Called by every wait of the main loop (and its long loops): proof that the loop turns."""
    if HEARTBEAT is not None:
        HEARTBEAT.beat()


# ---------------------------------------------------------------------------------------------------------
# The scenario: only what the compensator uses, checked with a message naming the file and key.


def read_scenario(path):
    import tomllib  # noqa: PLC0415 (Python 3.11+)

    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as e:
        raise ConfigError(f"{path}: cannot read the scenario: {e}") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: {e}") from e
    run = doc.get("run")
    if not isinstance(run, dict):
        raise ConfigError(f"{path}: missing table [run]")

    def number(key, default=None):
        value = run.get(key, default)
        if value is None:
            raise ConfigError(f"{path}: missing key '{key}' in [run]")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{path}: [run] {key} = {value!r}: expected a finite number")
        return float(value)

    duration_s, rate_hz, cycle_s, speed = number("duration_s"), number("rate_hz"), number("cycle_s"), number("speed", 0.0)
    if duration_s <= 0 or rate_hz <= 0:
        raise ConfigError(f"{path}: [run] duration_s = {duration_s}, rate_hz = {rate_hz}: both must be > 0")
    if not 0 < cycle_s <= duration_s:
        raise ConfigError(f"{path}: [run] cycle_s = {cycle_s}: must be > 0 and <= duration_s ({duration_s})")
    if speed < 0:
        raise ConfigError(f"{path}: [run] speed = {speed}: must be >= 0")
    return {"duration_s": duration_s, "rate_hz": rate_hz, "cycle_s": cycle_s, "speed": speed}


# ---------------------------------------------------------------------------------------------------------
# The bus: services opened with the Rust side's settings (protocol/src/services.rs, protocol/src/bus.rs).

STREAM_BUFFER = 1024
MAX_SUBSCRIBERS = 8
BATCH_EVERY = 128
BATCH_MAX_AGE_NS = 5_000_000
ACK_BUFFER = 16
ATTACH_TIMEOUT_S = 10.0
STOP_POLL_S = 0.2
TICK_S = 1.0
TICK_FOUND_DATA_AGE_NS = 250_000_000
MAX_RESETS = 16
HISTORY_WAIT_S = 1.0
ESTIMATE_WAIT_S = 2.0
LOG_EVERY = 1000
STOP_CHECK_EVERY = 1024


def validate_prefix(prefix):
    if not prefix:
        raise ConfigError(f"invalid prefix {prefix!r}: it is empty")
    if len(prefix) > 64:
        raise ConfigError(f"invalid prefix {prefix!r}: it is longer than 64 characters")
    if not all(ch.isascii() and (ch.isalnum() or ch == "-") for ch in prefix):
        raise ConfigError(f"invalid prefix {prefix!r}: only ASCII letters, digits and '-' are allowed "
                          "('_' separates the prefix from iceoryx2's file names)")


class Bus:
    """One iceoryx2 node named ``compensator`` under the prefix ``<prefix>_``."""

    def __init__(self, iox2, prefix):
        self.iox2 = iox2
        self.prefix = prefix
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        self.config = iox2.config.global_config()
        self.config.global_cfg.prefix = iox2.FileName.new(f"{prefix}_")
        # Dead nodes are removed explicitly (cleanup_dead_nodes), after the raw subscription of a restart.
        self.config.global_cfg.node.cleanup_dead_nodes_on_creation = False
        self.node = (iox2.NodeBuilder.new().name(iox2.NodeName.new(PROCESS)).config(self.config)
                     .create(iox2.ServiceType.Ipc))

    def cleanup_dead_nodes(self):
        """What dead processes of the prefix left behind (a SIGKILLed publisher keeps its slot otherwise)."""
        removed = failed = 0
        for state in self.iox2.Node.list(self.iox2.ServiceType.Ipc, self.config):
            if type(state).__name__ == "Dead":
                try:
                    state._0.try_remove_stale_resources()
                    removed += 1
                except Exception:  # noqa: BLE001 (already cleaned by another process, or no permission)
                    failed += 1
        if removed or failed:
            log(f"removed the stale resources of {removed} dead process(es) under prefix '{self.prefix}'"
                + (f" ({failed} could not be cleaned)" if failed else ""))

    def pubsub(self, name, payload, history, buffer, safe_overflow, max_publishers=1, max_subscribers=MAX_SUBSCRIBERS,
               open_only=False):
        """Opens (or creates) a publish-subscribe service with these settings. ``open_only``: the settings are
        minimum requirements of an existing service; None while the service does not exist."""
        iox2 = self.iox2
        builder = (self.node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(payload)
                   .history_size(history).subscriber_max_buffer_size(buffer).enable_safe_overflow(safe_overflow)
                   .max_publishers(max_publishers).max_subscribers(max_subscribers))
        try:
            return builder.open() if open_only else builder.open_or_create()
        except (iox2.PublishSubscribeOpenOrCreateError, iox2.PublishSubscribeOpenError) as e:
            if open_only and "DoesNotExist" in str(e):
                return None
            what = str(e)
            if "IncompatibleTypes" in what:
                raise ConfigError(f"service '{name}' exists with an incompatible payload type (expected "
                                  f"{payload.type_name()}, {ctypes.sizeof(payload)} bytes): {what}") from e
            if "DoesNotSupport" in what or "Incompatible" in what:
                raise ConfigError(
                    f"service '{name}' exists under prefix '{self.prefix}' with settings incompatible with this "
                    f"process's (history {history}, buffer {buffer}, safe overflow {'on' if safe_overflow else 'off'}, "
                    f"{max_publishers} publisher(s), {max_subscribers} subscriber(s)): {what}") from e
            raise RuntimeError(f"cannot open service '{name}' under prefix '{self.prefix}': {what}") from e

    def event(self, name):
        iox2 = self.iox2
        try:
            return (self.node.service_builder(iox2.ServiceName.new(name)).event().max_notifiers(1)
                    .max_listeners(MAX_SUBSCRIBERS).open_or_create())
        except iox2.EventOpenOrCreateError as e:
            raise RuntimeError(f"cannot open event service '{name}' under prefix '{self.prefix}': {e}") from e


def copy_payload(sample, cls):
    """The payload copied out of shared memory; the sample is released at once."""
    value = cls.from_buffer_copy(ctypes.string_at(sample.payload_ptr, ctypes.sizeof(cls)))
    sample.delete()
    return value


def reset_listener(listener):
    """try_wait until it reports nothing (the lost wake-up guard of protocol/src/waiter.rs, step 2)."""
    for _ in range(MAX_RESETS):
        if not listener.try_wait():
            return


class NavOutput:
    """The sending end of ``selforg/nav``: publisher, notifiers of ``nav/event`` and ``nav/batch``, the attach
    handshake (sender side) and the batch rule."""

    def __init__(self, bus, blocking):
        iox2 = bus.iox2
        self.iox2 = iox2
        self.factory = bus.pubsub("selforg/nav", NavSample, 0, STREAM_BUFFER, False)
        # The acknowledgement subscriber exists before the data publisher, so no acknowledgement is missed.
        self.acks = None
        if blocking:
            self.ack_factory = bus.pubsub("selforg/nav/attached", AttachAck, 0, ACK_BUFFER, True,
                                          max_publishers=MAX_SUBSCRIBERS, max_subscribers=1)
            try:
                self.acks = self.ack_factory.subscriber_builder().buffer_size(ACK_BUFFER).create()
            except iox2.SubscriberCreateError as e:
                raise ConfigError(f"a publisher for 'selforg/nav' already exists (another compensator running "
                                  f"under prefix {bus.prefix}?): {e}") from e
        strategy = iox2.BackpressureStrategy.RetryUntilDelivered if blocking else iox2.BackpressureStrategy.DiscardData
        try:
            self.publisher = self.factory.publisher_builder().backpressure_strategy(strategy).create()
        except iox2.PublisherCreateError as e:
            if "ExceedsMaxSupportedPublishers" in str(e):
                raise ConfigError(f"a publisher for 'selforg/nav' already exists (another compensator running "
                                  f"under prefix {bus.prefix}?)") from e
            raise
        # Subscribers that predate the publisher must acknowledge it before the first sample (iceoryx2 opens
        # their end of the connection only when they poll). The Python API counts them but cannot list their
        # ids, so the wait ends when as many distinct subscribers have acknowledged this publisher.
        self.pending = self.factory.dynamic_config.number_of_subscribers if blocking else 0
        self.attach_pending = blocking
        self.event_factory = bus.event("selforg/nav/event")
        self.batch_factory = bus.event("selforg/nav/batch")
        try:
            self.notifier = self.event_factory.notifier_builder().create()
            self.batch_notifier = self.batch_factory.notifier_builder().create()
        except iox2.NotifierCreateError as e:
            raise ConfigError(f"a publisher for 'selforg/nav' already exists (another compensator running "
                              f"under prefix {bus.prefix}?): {e}") from e
        self.batch_pending = 0
        self.batch_oldest_ns = 0
        self.sent = 0

    def await_attachment(self, stop_requested):
        """Wakes the subscribers that predate this publisher every millisecond until each has acknowledged it
        (or is gone), for at most ATTACH_TIMEOUT_S."""
        self.attach_pending = False
        if self.acks is None or self.pending == 0:
            return
        me = self.publisher.id.value
        acknowledged = set()
        started = time.monotonic()
        deadline = started + ATTACH_TIMEOUT_S
        log(f"selforg/nav: waiting for {self.pending} subscriber(s) that predate this publisher to acknowledge it")
        while True:
            self.publisher.update_connections()
            while (sample := self.acks.receive()) is not None:
                ack = copy_payload(sample, AttachAck)
                if ack.publisher_id[0] | (ack.publisher_id[1] << 64) == me:
                    acknowledged.add(ack.subscriber_id[0] | (ack.subscriber_id[1] << 64))
            if len(acknowledged) >= min(self.pending, self.factory.dynamic_config.number_of_subscribers) or stop_requested():
                log(f"selforg/nav: acknowledged by {len(acknowledged)} subscriber(s) in "
                    f"{(time.monotonic() - started) * 1e3:.1f} ms")
                return
            if time.monotonic() >= deadline:
                log(f"selforg/nav: {self.pending - len(acknowledged)} subscriber(s) that existed before this "
                    "publisher did not connect in time; they may miss samples once their buffer is full")
                return
            self.notifier.notify()
            self.batch_notifier.notify()
            self.batch_pending = 0
            beat()
            time.sleep(0.001)

    def send(self, nav, stop_requested):
        """Publishes, then notifies nav/event (when delivered) and counts the sample towards the batch."""
        if self.attach_pending:
            self.await_attachment(stop_requested)
        sample = self.publisher.loan_uninit().write_payload(nav)
        delivered = sample.send()
        self.sent += 1
        if delivered:
            self.notifier.notify()
            if self.batch_pending == 0:
                self.batch_oldest_ns = monotonic_ns()
            self.batch_pending += 1
            if self.batch_pending >= BATCH_EVERY:
                self.flush()
        return delivered

    def flush(self):
        if self.batch_pending:
            self.batch_pending = 0
            self.batch_notifier.notify()

    def batch_due_ns(self):
        return self.batch_oldest_ns + BATCH_MAX_AGE_NS if self.batch_pending else None

    def close(self):
        """Notifies the open batch, then drops the ports (nothing is left in shared memory)."""
        self.flush()
        for port in (self.publisher, self.notifier, self.batch_notifier, self.acks):
            if port is not None:
                port.delete()


class RawInput:
    """The receiving end of ``selforg/raw``, woken per sample on ``raw/event``.

    The attach handshake, receiver side: the Rust receivers publish one ``AttachAck`` per publisher on
    ``raw/attached``, which needs the publishers' ids; iceoryx2 0.10's Python API cannot list them. So this
    receiver creates its subscriber only once the raw publisher exists (a subscriber created after the
    publisher is connected at creation and is never waited for), and when sensor-sim restarts (a new node
    publishing raw, seen within CHECK_PUBLISHER_S) it drains and re-creates its subscriber: the new publisher
    waits only for subscribers that acknowledged it *or are gone*.

    The service is opened, not created, with the subscriber's minimum requirements (no history, buffer 1024,
    safe overflow off, 1 publisher, 8 subscribers): its creator (sensor-sim, estimator or recorder, all opening
    it before the publisher exists) fixes the history it keeps for a resuming estimator.
    """

    CHECK_PUBLISHER_S = 0.05

    def __init__(self, bus):
        self.bus = bus
        self.factory = None
        self.event_factory = bus.event("selforg/raw/event")
        self.listener = self.event_factory.listener_builder().create()
        self.subscriber = None
        self.publisher_node = None
        self.next_check = 0.0

    def publisher_node_id(self):
        """The id of the live node named sensor-sim attached to the raw service, if any."""
        for state in self.factory.nodes:
            if type(state).__name__ == "Alive":
                details = state._0.details
                if details is not None and details.name.as_str() == "sensor-sim" and self.factory.dynamic_config.number_of_publishers > 0:
                    return state._0.id.value
        return None

    def try_connect(self):
        """Subscribes if raw exists and has its publisher; whether it is subscribed."""
        if self.subscriber is not None:
            return True
        if self.factory is None:
            self.factory = self.bus.pubsub("selforg/raw", RawSample, 0, STREAM_BUFFER, False, open_only=True)
        if self.factory is not None and self.factory.dynamic_config.number_of_publishers > 0:
            self.publisher_node = self.publisher_node_id()
            self.subscriber = self.factory.subscriber_builder().buffer_size(STREAM_BUFFER).history_request(0).create()
            return True
        return False

    def connect(self, stop_requested):
        """Waits (sleeping 2 ms per look) until raw exists and has its publisher, then subscribes."""
        while not stop_requested():
            if self.try_connect():
                return True
            beat()
            time.sleep(0.002)
        return False

    def publisher_changed(self):
        """Rate-limited: whether another sensor-sim node publishes raw now than when this subscriber was made."""
        now = time.monotonic()
        if now < self.next_check:
            return False
        self.next_check = now + self.CHECK_PUBLISHER_S
        node = self.publisher_node_id()
        if self.publisher_node is None:
            self.publisher_node = node
            return False
        return node is not None and node != self.publisher_node

    def resubscribe(self):
        self.subscriber.delete()
        self.publisher_node = self.publisher_node_id()
        self.subscriber = self.factory.subscriber_builder().buffer_size(STREAM_BUFFER).history_request(0).create()

    def try_recv(self):
        sample = self.subscriber.receive()
        return None if sample is None else copy_payload(sample, RawSample)

    def has_samples(self):
        return self.subscriber.has_samples()

    def close(self):
        for port in (self.subscriber, self.listener):
            if port is not None:
                port.delete()


class EstimateInput:
    """The receiving end of ``selforg/estimate`` (history 1), woken on ``estimate/event``."""

    def __init__(self, bus):
        self.factory = bus.pubsub("selforg/estimate", Estimate, 1, 64, True)
        self.subscriber = self.factory.subscriber_builder().buffer_size(64).history_request(1).create()
        self.event_factory = bus.event("selforg/estimate/event")
        self.listener = self.event_factory.listener_builder().create()

    def try_recv(self):
        sample = self.subscriber.receive()
        return None if sample is None else copy_payload(sample, Estimate)

    def has_samples(self):
        return self.subscriber.has_samples()

    def close(self):
        self.subscriber.delete()
        self.listener.delete()


class Waiter:
    """Blocks in an iceoryx2 WaitSet on some listeners, following protocol/src/waiter.rs: before every block,
    due nav batches are notified, the listeners are reset (try_wait until empty) and the receivers looked at
    once more; it blocks only when all are empty, at most until the next tick, batch, deadline or STOP_POLL_S."""

    READY, TICK, TIMEOUT, STOP = "ready", "tick", "timeout", "stop"

    def __init__(self, iox2, inputs, nav, tick_s=None):
        self.iox2 = iox2
        self.inputs = inputs
        self.nav = nav
        self.waitset = iox2.WaitSetBuilder.new().create(iox2.ServiceType.Ipc)
        self.guards = [self.waitset.attach_notification(i.listener) for i in inputs]
        self.tick_s = tick_s
        self.next_tick = time.monotonic() + tick_s if tick_s else None
        self.needs_reset = [True] * len(inputs)
        self.stop = False
        self.woke_without_event = False

    def stop_requested(self):
        return STOP or self.stop

    def _take_tick(self):
        if self.next_tick is not None and time.monotonic() >= self.next_tick:
            self.next_tick = time.monotonic() + self.tick_s
            return True
        return False

    def poll_stop(self):
        """Picks up a stop request iceoryx2's signal handler recorded while no wait was running."""
        if self.stop_requested():
            return True
        _, result = self.waitset.wait_and_process_with_timeout(self.iox2.Duration.from_nanos(0))
        if result in (self.iox2.WaitSetRunResult.Interrupt, self.iox2.WaitSetRunResult.TerminationRequest):
            self.stop = True
        return self.stop

    def wait(self, timeout_s=None):
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        iox2 = self.iox2
        while True:
            beat()
            if self.stop_requested():
                return Waiter.STOP
            now_ns = monotonic_ns()
            due = self.nav.batch_due_ns() if self.nav else None
            if due is not None and due <= now_ns:
                self.nav.flush()
                due = None
            for k, i in enumerate(self.inputs):
                if self.needs_reset[k]:
                    reset_listener(i.listener)
                    self.needs_reset[k] = False
            if any(i.has_samples() for i in self.inputs):
                if self.poll_stop():
                    return Waiter.STOP
                return Waiter.TICK if self._take_tick() else Waiter.READY
            now = time.monotonic()
            limit = now + STOP_POLL_S
            for t in (self.next_tick, deadline, None if due is None else now + (due - now_ns) / 1e9):
                if t is not None:
                    limit = min(limit, t)
            ids, result = self.waitset.wait_and_process_with_timeout(
                iox2.Duration.from_nanos(max(0, int((limit - time.monotonic()) * 1e9))))
            beat()
            if result in (iox2.WaitSetRunResult.Interrupt, iox2.WaitSetRunResult.TerminationRequest):
                self.stop = True
                return Waiter.STOP
            fired = [any(a.has_event_from(g) for a in ids) for g in self.guards]
            if any(fired):
                self.needs_reset = fired
                self.woke_without_event = False
            else:
                self.needs_reset = [True] * len(self.inputs)
                self.woke_without_event = True
            if self._take_tick():
                return Waiter.TICK
            if any(fired):
                return Waiter.READY
            if deadline is not None and time.monotonic() >= deadline:
                return Waiter.TIMEOUT

    def close(self):
        for g in self.guards:
            g.delete()
        self.waitset.delete()


# ---------------------------------------------------------------------------------------------------------
# The process.


class Handler:
    """Screens, compensates and publishes one raw sample (``Handler::take``)."""

    def __init__(self, counters, nav, run_dir, stop_requested):
        self.counters = counters
        self.nav = nav
        self.run_dir = run_dir
        self.stop_requested = stop_requested
        self.last = None
        self.last_gap = None
        self.out = NavSample()

    def take(self, raw, active):
        received_ns = monotonic_ns()
        c = self.counters
        c.raw_received += 1
        if self.last_gap is not None and self.last_gap[0] == raw.sensor_instance and raw.seq > self.last_gap[1] + 1:
            c.raw_gaps += raw.seq - self.last_gap[1] - 1
        self.last_gap = (raw.sensor_instance, raw.seq)
        rejection = screen(raw, self.last)
        if rejection is not None:
            why, what = rejection
            count = c.rejected.get(why, 0) + 1
            c.rejected[why] = count
            if count <= 5 or count % LOG_EVERY == 0:
                log(f"rejected sample ({why}, {count} so far): {what}")
            return
        self.last = (raw.sensor_instance, raw.seq, raw.t_s)
        out = self.out
        compensate(raw, active, out)
        out.received_ns = received_ns
        c.nav_degraded += out.degraded
        out.published_ns = monotonic_ns()
        self.nav.send(out, self.stop_requested)
        c.nav_published += 1
        if c.nav_published == 1:
            log(f"first sample published since start (pid {os.getpid()})")
            write_status(self.run_dir)


def take_estimate(e, counters, compensations):
    counters.estimates_received += 1
    active = compensations.newest
    if active is not None and e.compensation_id < active.id:
        counters.estimates_out_of_order += 1
        return
    if active is None or active.id != e.compensation_id:
        log(f"applying compensation id {e.compensation_id} from cycle {e.cycle} (origin {e.compensation_origin_s} s)")
    compensations.receive(ActiveCompensation(e), e.published_ns < STARTED_MONO_NS)


def drain_estimates(estimates, counters, compensations):
    n = 0
    while (e := estimates.try_recv()) is not None:
        take_estimate(e, counters, compensations)
        n += 1
    return n


def estimate_before_start(run_dir):
    """Whether the estimator has published an estimate in this run (its status file,
    DIR/checkpoints/estimator.status.json, runtime::EstimatorStatus, names the cycle of the last one), so this
    instance waits (<= HISTORY_WAIT_S) for the latest one from the history before the first sample. The Rust
    compensator asks the same."""
    try:
        with open(run_dir.estimator_status(), encoding="utf-8") as f:
            status = json.load(f)
    except (OSError, ValueError):
        return False
    return status.get("last_estimate_cycle") is not None


def run(iox2, args):
    global HEARTBEAT
    run_dir = RunDir(args.run_dir)
    HEARTBEAT = Heartbeat(os.path.join(run_dir.root, "status", f"{PROCESS}.beat"))
    scenario = read_scenario(args.scenario)
    validate_prefix(args.prefix)
    run_dir.create()
    try:
        import importlib.metadata  # noqa: PLC0415

        package = importlib.metadata.version("iceoryx2")
    except Exception:  # noqa: BLE001 (only for the log line)
        package = "?"
    log(f"Python compensator (Python {sys.version.split()[0]}, iceoryx2 {package}, pid {os.getpid()}), prefix "
        f"'{args.prefix}', {'as fast as possible' if scenario['speed'] == 0.0 else 'paced'}")
    if args.busy_poll:
        log("--busy-poll is not supported by the Python compensator: it blocks in a WaitSet")
    as_fast = scenario["speed"] == 0.0
    cycle_s = scenario["cycle_s"]
    bus = Bus(iox2, args.prefix)
    # A restarted compensator subscribes raw before it removes its dead predecessor's resources: that removal
    # unblocks a sensor-sim waiting on the dead subscriber's full buffer, and its samples must find this one.
    raw = RawInput(bus)
    raw.try_connect()
    bus.cleanup_dead_nodes()
    estimates = EstimateInput(bus)
    nav = NavOutput(bus, blocking=as_fast)
    counters = Counters()
    compensations = Compensations()

    if estimate_before_start(run_dir):
        # A restart: the latest estimate comes from the service's history (the estimator republishes it).
        waiter = Waiter(iox2, [estimates], nav)
        deadline = time.monotonic() + HISTORY_WAIT_S
        while True:
            drain_estimates(estimates, counters, compensations)
            if raw.subscriber is not None:
                raw.has_samples()  # a poll opens the subscriber's end of new connections (see RawInput)
            left = deadline - time.monotonic()
            if compensations.newest is not None or left <= 0 or waiter.wait(left) == Waiter.STOP:
                break
        waiter.close()
        if compensations.newest is None:
            log(f"no estimate from the history within {HISTORY_WAIT_S} s: nav is uncompensated (degraded) until one arrives")

    main_waiter = Waiter(iox2, [raw, estimates], nav, tick_s=TICK_S)
    estimate_waiter = Waiter(iox2, [estimates], nav)
    stop_requested = main_waiter.stop_requested
    ports = [nav, raw, estimates]
    if not raw.connect(stop_requested):
        return finish(run_dir, counters, [main_waiter, estimate_waiter, *ports])
    handler = Handler(counters, nav, run_dir, stop_requested)
    held = None
    hold_for_estimates = True
    stopping = False
    while not stopping:
        due_boundary = None
        while due_boundary is None:
            # A sample held for its estimate is compensated at once (it waited in the estimate phase already).
            if held is None:
                outcome = main_waiter.wait()
            else:
                outcome = Waiter.STOP if main_waiter.poll_stop() else Waiter.READY
            if outcome == Waiter.STOP:
                stopping = True
                break
            if outcome == Waiter.TICK:
                nav.publisher.update_connections()
                counters.save(run_dir)
            if drain_estimates(estimates, counters, compensations):
                hold_for_estimates = True
            taken = 0
            while True:
                sample = held if held is not None else raw.try_recv()
                held = None
                if sample is None:
                    if raw.publisher_changed():
                        log("a new sensor-sim publishes raw: subscribing anew (the attach handshake's 'gone')")
                        raw.resubscribe()
                    break
                if main_waiter.woke_without_event:
                    main_waiter.woke_without_event = False
                    if monotonic_ns() - sample.origin_ns > TICK_FOUND_DATA_AGE_NS:
                        counters.tick_found_data += 1
                if as_fast and hold_for_estimates:
                    due_boundary = estimate_due(sample, compensations.newest, cycle_s)
                    if due_boundary is not None:
                        held = sample
                        break
                handler.take(sample, compensations.for_sample(sample.t_s))
                taken += 1
                if taken % STOP_CHECK_EVERY == 0:
                    beat()
                    if main_waiter.poll_stop():
                        stopping = True
                        break
            if stopping:
                break
        if stopping:
            break
        # In simulated time the estimate of the cycle that ended at the boundary exists before the next sample.
        deadline = time.monotonic() + ESTIMATE_WAIT_S
        while compensations.newest is None or compensations.newest.cycle_end_s < due_boundary:
            left = deadline - time.monotonic()
            if left <= 0:
                hold_for_estimates = False
                log(f"no estimate for the cycle ending at {due_boundary} s within {ESTIMATE_WAIT_S} s: "
                    "compensating with what there is until one arrives")
                break
            if estimate_waiter.wait(min(left, 0.05)) == Waiter.STOP:
                stopping = True
                break
            drain_estimates(estimates, counters, compensations)
    return finish(run_dir, counters, [main_waiter, estimate_waiter, *ports])


def finish(run_dir, counters, closing):
    """The waiters, then the ports (nav first: its open batch is notified), then the last stats."""
    for c in closing:
        c.close()
    counters.save(run_dir)
    log(f"stopped: {json.dumps(counters.as_dict(), separators=(',', ':'))}")
    return EXIT_OK


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="compensator.py",
                                     description="Applies the newest compensation to every raw sample and publishes nav")
    parser.add_argument("command", nargs="?", default="run", choices=["run"], help="the pipeline process (default)")
    parser.add_argument("--prefix", default=os.environ.get("SELFORG_PREFIX", "selforg"))
    parser.add_argument("--run-dir", default=os.environ.get("SELFORG_RUN_DIR", "runs/latest"))
    parser.add_argument("--scenario", default=os.environ.get("SELFORG_SCENARIO", "scenarios/default.toml"))
    parser.add_argument("--busy-poll", action="store_true",
                        default=os.environ.get("SELFORG_BUSY_POLL", "").lower() in ("1", "true"))
    return parser.parse_args(argv)


def main(argv):
    try:
        args = parse_args(argv)
    except SystemExit as e:  # argparse: 0 for --help, 2 for a usage error
        return int(e.code or 0)
    try:
        iox2 = import_iceoryx2()
        return run(iox2, args)
    except ConfigError as e:
        log(str(e))
        return EXIT_CONFIG
    except Exception as e:  # noqa: BLE001 (a runtime failure: reported, exit 1, the launcher may respawn)
        import traceback  # noqa: PLC0415

        traceback.print_exc(file=sys.stderr)
        log(f"{type(e).__name__}: {e}")
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
