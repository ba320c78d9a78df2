#!/usr/bin/env python3
"""The INS errors of the local-level model as pyins builds it: the independent reference of
tests/tests/local_level_model.rs (docs/local-level.md, "How it is checked").

For each case of a JSON spec, a list of
    {"name": ..., "latitude_deg": ..., "longitude_deg": ..., "velocity_n_mps": ..., "velocity_e_mps": ...,
     "disturbance": KEY, "value": ..., "rate_hz": ..., "duration_s": ...}
it builds pyins's F, B_gyro, B_accel (pyins.error_model.InsErrorModel(with_altitude=False).system_matrices) and
its output matrix (transform_to_output) along the reference trajectory — at rest, or the constant NED velocity
from the start position, level, heading along the track, the latitude and longitude integrated with pyins's
WGS84 radii — integrates x' = F x + B_gyro gyro + B_accel accel from the one disturbance, and writes
DIR/NAME.csv with the columns of `sensor-sim ins-errors`
(t_s,position_n_m,position_e_m,velocity_n_mps,velocity_e_mps,roll_rad,pitch_rad,heading_rad; angles in radians,
pyins gives degrees).

At rest the model is time-invariant and the solution is exact: one expm of the augmented matrix
(x, u)' = [[F, B], [0, 0]] (x, u) over a sample interval, applied sample by sample. On a course F depends on
the latitude alone (B and the output matrix on the constant velocity and heading): pyins's F is evaluated on 65
latitudes spanning the course and interpolated entry by entry with a cubic spline (relative error of order
(step)^4 ~ 1e-15 over the fraction of a degree a course covers), and the state and the position are integrated
together with scipy's DOP853 at rtol 1e-12.

Usage: pyins_reference.py SPEC.json OUT_DIR
"""
import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.integrate
import scipy.interpolate
import scipy.linalg
from pyins import earth
from pyins.error_model import InsErrorModel

MODEL = InsErrorModel(with_altitude=False)

# The 12 INS disturbances: where each enters (initial state index, or gyro / accel axis).
INITIAL = ["initial_position_n_m", "initial_position_e_m", "initial_velocity_n_mps", "initial_velocity_e_mps",
           "initial_tilt_n_rad", "initial_tilt_e_rad", "initial_azimuth_rad"]
GYRO = ["gyro_drift_x_radps", "gyro_drift_y_radps", "gyro_drift_z_radps"]
ACCEL = ["accel_bias_x_mps2", "accel_bias_y_mps2"]
# Output rows of transform_to_output (9 outputs: DRN, DRE, DRD, DVN, DVE, DVD, DROLL, DPITCH, DHEADING) kept.
OUTPUT_ROWS = [0, 1, 3, 4, 6, 7, 8]
HEADER = "t_s,position_n_m,position_e_m,velocity_n_mps,velocity_e_mps,roll_rad,pitch_rad,heading_rad"


def pva(lat_deg, lon_deg, vn, ve):
    heading = 0.0 if vn == 0.0 and ve == 0.0 else math.degrees(math.atan2(ve, vn))
    return pd.Series({"lat": lat_deg, "lon": lon_deg, "alt": 0.0, "VN": vn, "VE": ve, "VD": 0.0,
                      "roll": 0.0, "pitch": 0.0, "heading": heading})


def matrices(point):
    f, b_gyro, b_accel = MODEL.system_matrices(point)
    h = MODEL.transform_to_output(point)[OUTPUT_ROWS].copy()
    h[4:] *= math.pi / 180.0
    return f, np.hstack([b_gyro, b_accel[:, :2]]), h


def forcing(case):
    """The augmented initial value (x0, u) of the case's one disturbance."""
    z = np.zeros(12)
    key, value = case["disturbance"], case["value"]
    if key in INITIAL:
        z[INITIAL.index(key)] = value
    elif key in GYRO:
        z[7 + GYRO.index(key)] = value
    elif key in ACCEL:
        z[10 + ACCEL.index(key)] = value
    else:
        raise SystemExit(f"pyins_reference.py: {key} is not one of the 12 INS disturbances")
    return z


def position_rate(lat_deg, vn, ve):
    rn, re, _ = earth.principal_radii(lat_deg, 0.0)
    return np.degrees([vn / rn, ve / (re * math.cos(math.radians(lat_deg)))])


def at_rest(motion, times, z0):
    """The outputs (samples x 7 x cases) for the initial values z0 (12 x cases) at rest."""
    f, b, h = matrices(pva(motion["latitude_deg"], motion["longitude_deg"], 0.0, 0.0))
    aug = np.zeros((12, 12))
    aug[:7, :7], aug[:7, 7:] = f, b
    step = scipy.linalg.expm(aug / motion["rate_hz"])
    z = z0.copy()
    out = np.empty((len(times), 7, z0.shape[1]))
    for k in range(len(times)):
        out[k] = h @ z[:7]
        z = step @ z
    return out


def latitude_span(case, duration_s):
    """The latitudes the course covers (with a margin), from a coarse integration of the position."""
    vn, ve = case["velocity_n_mps"], case["velocity_e_mps"]
    sol = scipy.integrate.solve_ivp(lambda _t, z: position_rate(z[0], vn, ve)[:1], (0.0, duration_s),
                                    [case["latitude_deg"]], rtol=1e-10)
    lats = sol.y[0]
    margin = 0.01 + 0.05 * (lats.max() - lats.min())
    return lats.min() - margin, lats.max() + margin


def on_course(motion, times, z0):
    """The outputs (samples x 7 x cases) for the initial values z0 (12 x cases) on the course."""
    vn, ve, lon0 = motion["velocity_n_mps"], motion["velocity_e_mps"], motion["longitude_deg"]
    _, b, h = matrices(pva(motion["latitude_deg"], lon0, vn, ve))
    low, high = latitude_span(motion, times[-1])
    grid = np.linspace(low, high, 65)
    f_of_lat = scipy.interpolate.CubicSpline(grid, np.array([matrices(pva(lat, lon0, vn, ve))[0] for lat in grid]))
    n = z0.shape[1]

    def rate(_t, y):
        z = y[:-2].reshape(12, n)
        dz = np.zeros_like(z)
        dz[:7] = f_of_lat(y[-2]) @ z[:7] + b @ z[7:]
        return np.concatenate([dz.ravel(), position_rate(y[-2], vn, ve)])

    y0 = np.concatenate([z0.ravel(), [motion["latitude_deg"], lon0]])
    scale = np.concatenate([np.abs(z0).max(axis=0)[None, :].repeat(12, 0).ravel() * 1e-14 + 1e-300,
                            [1e-13, 1e-13]])
    sol = scipy.integrate.solve_ivp(rate, (0.0, times[-1]), y0, method="DOP853", t_eval=times,
                                    rtol=1e-12, atol=scale)
    if not sol.success:
        raise SystemExit(f"pyins_reference.py: {sol.message}")
    z = sol.y[:-2].reshape(12, n, len(times))
    return np.einsum("ij,jck->kic", h, z[:7])


MOTION_KEYS = ["latitude_deg", "longitude_deg", "velocity_n_mps", "velocity_e_mps", "rate_hz", "duration_s"]


def run(motion, cases, out_dir):
    """All cases of one motion at once: the disturbances are the columns of one augmented state matrix."""
    n = int(math.floor(motion["duration_s"] * motion["rate_hz"] * (1 + 1e-12)))
    times = np.arange(n) / motion["rate_hz"]
    z0 = np.array([forcing(c) for c in cases]).T
    moving = motion["velocity_n_mps"] != 0.0 or motion["velocity_e_mps"] != 0.0
    errors = on_course(motion, times, z0) if moving else at_rest(motion, times, z0)
    for j, case in enumerate(cases):
        table = np.column_stack([times, errors[:, :, j]])
        np.savetxt(Path(out_dir) / f"{case['name']}.csv", table, fmt="%.17g", delimiter=",", header=HEADER,
                   comments="")


def main():
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    groups = {}
    for case in json.loads(Path(sys.argv[1]).read_text()):
        motion = {k: float(case.get(k, 0.0)) for k in MOTION_KEYS}
        groups.setdefault(tuple(motion.items()), (motion, []))[1].append(case)
    for motion, cases in groups.values():
        run(motion, cases, sys.argv[2])


if __name__ == "__main__":
    main()
