"""Golden values: behaviour pinned across versions, stored as values and compared with a
stated tolerance (never as hashes: results differ in the last bits between CPUs, BLAS
kernels and numba targets).

What they pin, and where they came from:

* ``data/single_mode_golden.json`` + ``.npz``: the outputs of ``resimulate`` of the two
  shipped recordings (``recordings/*.mcap``), the behaviour of the single-mode engine from
  before banks. Risk and squeal-flag messages in full (log times, flags, levels and
  reasons exact; the eigenvalue fields are checked against LAPACK in the test instead);
  vibration: the count and every log time exactly, the values of every 10th message.
* ``data/direction_golden.npz``: the forward (v > 0) kernel outputs of
  ``tests/test_direction.py``, the behaviour of the paper law before it became
  direction-aware.

Both were re-recorded (``python tests/goldens.py``, issue 19) from the code whose outputs
gave the SHA-256 digests they replace, on the same machine, in the same run as those
digests were checked (an Intel Xeon with AVX-512, numba's host target).
"""

import json
import re
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DATA = HERE / "data"
EPS = float(np.finfo(float).eps)

RECORDINGS = ("bench_decel_inputs", "node_decel_run")
VIB_FIELDS = ("x", "y", "x_dot", "y_dot", "friction_coefficient", "sliding_speed", "brake_force",
              "window_s", "y_dot_peak", "y_dot_rms", "dominant_freq_hz")
#: Every n-th vibration message's values are stored (all log times are).
VIB_EVERY = 10
#: The SquealRisk fields that come from the eigenvalues themselves (checked against LAPACK
#: at each message's inputs by the test, not stored), and the growth printed in the reason.
EIGEN_FIELDS = ("max_real_part", "min_damping_ratio", "squeal_freq_hz", "speed_margin",
                "mode_max_real_part", "mode_freq_hz", "mode_critical_speed")
RISK_FIELDS = ("squeal", "level", "hopf_margin", "sliding_speed", "brake_force", "reason",
               "mode_names", "mode_level", "mode_squeal", "mode_hopf_margin")

#: Steps per period and the oscillation the kernels integrate (NOTES: RK4, 40 steps per
#: period of the ~7.2 kHz mode-coupling oscillation).
STEPS_PER_S = 40 * 7200.0


def trajectory_rtol(duration_s):
    """Tolerance of a simulated trajectory against its golden, relative to each field's
    largest magnitude over the run.

    A rounding difference of ~EPS per step (another FMA contraction or vector width)
    accumulates over N steps; in the oscillation's phase it grows linearly (a neutrally
    stable limit cycle), so the drift is ~N EPS. Seen between numba's AVX-512 host target
    and ``generic`` with OpenBLAS Sandybridge: 2e-10 over the 11 s recordings (N = 3.2e6,
    N EPS = 7e-10). The bound is 100 N EPS (7e-8 over 11 s; 1e-9 over 20 ms runs).

    Parameters
    ----------
    duration_s : float
        Simulated time of the run [s].

    Returns
    -------
    float
    """
    return 100.0 * max(duration_s * STEPS_PER_S, 1.0) * EPS


def assert_close_fields(got, want, rtol, names, where=""):
    """Each column of ``got`` equals ``want`` within ``rtol`` of that column's largest
    magnitude in ``want`` (exactly where the golden column is constant zero).

    Parameters
    ----------
    got, want : ndarray, shape (n, k)
    rtol : float
    names : sequence of str, length k
    where : str
        Prefix of the failure message.
    """
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape, (where, got.shape, want.shape)
    for i, name in enumerate(names):
        scale = float(np.max(np.abs(want[:, i]))) if want.size else 0.0
        err = np.abs(got[:, i] - want[:, i])
        worst = int(np.argmax(err)) if err.size else 0
        assert err.size == 0 or err[worst] <= rtol * scale, \
            f"{where}{name}: |diff| {err[worst]:.3g} at row {worst} > {rtol:.3g} x {scale:.3g}"


def _plain(v):
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    return v.tolist() if hasattr(v, "tolist") else list(v) if isinstance(v, (list, tuple)) else v


def risk_values(msg, decode):
    """The stored fields of one SquealRisk message (the reason's growth number masked)."""
    r = decode(msg)
    out = {"log_time_ns": msg.log_time_ns}
    for k in RISK_FIELDS:
        v = _plain(getattr(r, k))
        out[k] = re.sub(r"growth \S+ 1/s", "growth G 1/s", v) if k == "reason" else v
    return out


def recording_outputs(path):
    """Golden record of one resimulated recording: ``(json part, arrays)``."""
    from brake_squeal.bag.reader import Bag
    bag = Bag(path)
    decode = bag.decoder()
    topics = {}
    for m in bag.messages(["/brake_squeal/vibration", "/brake_squeal/risk", "/brake_squeal/squeal"]):
        topics.setdefault(m.topic, []).append(m)
    vib = topics["/brake_squeal/vibration"]
    t = np.array([m.log_time_ns for m in vib], dtype=np.int64)
    values = np.array([[getattr(decode(m), f) for f in VIB_FIELDS] for m in vib[::VIB_EVERY]])
    part = {"/brake_squeal/risk": [risk_values(m, decode) for m in topics["/brake_squeal/risk"]],
            "/brake_squeal/squeal": [{"log_time_ns": m.log_time_ns, "data": bool(decode(m).data)}
                                     for m in topics["/brake_squeal/squeal"]],
            "/brake_squeal/vibration": {"count": len(vib), "first_log_time_ns": int(t[0])}}
    return part, {"t_diff": np.diff(t), "values": values}


def load_single_mode(name):
    """``(json part, arrays)`` of recording ``name`` from ``data/single_mode_golden.*``."""
    part = json.loads((DATA / "single_mode_golden.json").read_text())[name]
    with np.load(DATA / "single_mode_golden.npz") as z:
        arrays = {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith(name + "/")}
    return part, arrays


def _record_single_mode(tmp):
    from brake_squeal.bag.resimulate import resimulate
    parts, arrays = {}, {}
    for name in RECORDINGS:
        out = tmp / f"{name}.mcap"
        resimulate(ROOT / "recordings" / f"{name}.mcap", out=out)
        parts[name], arr = recording_outputs(out)
        arrays.update({f"{name}/{k}": v for k, v in arr.items()})
    (DATA / "single_mode_golden.json").write_text(json.dumps(parts, indent=None) + "\n")
    np.savez_compressed(DATA / "single_mode_golden.npz", **arrays)


def main():
    import tempfile
    sys.path.insert(0, str(HERE))
    import test_direction
    with tempfile.TemporaryDirectory() as tmp:
        _record_single_mode(Path(tmp))
    np.savez_compressed(DATA / "direction_golden.npz", **test_direction.forward_outputs())
    print(f"goldens written to {DATA}")


if __name__ == "__main__":
    main()
