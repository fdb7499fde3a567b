"""The node's measured side over real DDS: a microphone in audio_common's types (the test's
own rclpy publishers, tests/drivers/mic.py), J2521 frames on brake_squeal/measured beside the
prediction, the live scorecard, the temperature, and the diagnostics of a bad format, a low
rate and a stopped stream.

Levels are checked against the IEC 61672-1 table (not the package's formula): a tone of
A-weighted level L at a table frequency f has the sound pressure 20 uPa * 10^((L - A(f))/20),
with A(f) the table's value rounded to 0.1 dB, so +-0.05 dB of the +-1 dB tolerance is the
table's rounding and the rest the detector's (window leakage, 16-bit quantisation).
"""

import importlib.util
import json
import math

import pytest

pytestmark = pytest.mark.ros
if importlib.util.find_spec("rclpy") is None:  # pragma: no cover
    pytest.skip("rclpy not installed", allow_module_level=True)

import rostools  # noqa: E402

DOMAIN_LIVE, DOMAIN_DIAG = 187, 188
#: IEC 61672-1 Table 3: A-weighting [dB] at nominal frequencies [Hz].
A_TABLE = {1000.0: 0.0, 1250.0: 0.6, 2000.0: 1.2, 4000.0: 1.0, 8000.0: -1.1, 12500.0: -4.3}
P_REF = 20e-6
PA_PER_FS = 20.0
#: The default (paper) model squeals below this sliding speed at 100 N [m/s].
V_CRIT = 3.13
SLOW, FAST = 1.0, 5.5
#: Frames that end this long after a phase starts see only that phase [s] (the 125 ms
#: frame plus a chunk).
SETTLE_S = 0.2


def _pa(level_dba, freq_hz):
    """Sound pressure [Pa rms] of a tone of A-weighted level ``level_dba`` at a table frequency."""
    return P_REF * 10.0 ** ((level_dba - A_TABLE[freq_hz]) / 20.0)


def _params(tmp_path, name, **values):
    lines = ["brake_squeal_node:", "  ros__parameters:", "    wheel_joint: wheel"]
    lines += [f"    {k}: {json.dumps(v)}" for k, v in values.items()]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def _in_phase(frames, phase, settle_s=SETTLE_S):
    a, b = phase
    return [f for f in frames if a + settle_s * 1e9 <= f["stamp"] <= b]


def _status(diag, suffix):
    return [s for d in diag for name, s in d["status"].items() if name.endswith(suffix)]


#: Applications (pressure on) with gaps between: (speed, tone_hz, level_dba or None, noise_pa,
#: expected outcome). The noise is white at 0.02 Pa (~60 dB unweighted): 20 dB below the
#: 80 dB(A) tone, never squeal alone.
APPLICATIONS = ((FAST, 1250.0, 80.0, 0.02, "miss"),
                (SLOW, 4000.0, 75.0, 0.0, "hit"),
                (SLOW, None, None, 0.02, "false_alarm"),
                (FAST, 12500.0, 72.0, 0.0, "miss"),
                (FAST, 2000.0, 60.0, 0.0, "silent"),
                (FAST, 8000.0, 78.0, 0.0, "miss"))


def test_tone_levels_frequencies_prediction_and_scorecard_over_dds(tmp_path):
    from brake_squeal import stability
    from brake_squeal.params import ModelParams
    params = _params(tmp_path, "mic.yaml", mic_pa_per_full_scale=PA_PER_FS)
    phases = []
    for v, f, level, noise, _o in APPLICATIONS:
        phases.append(dict(dur=1.0, speed=v, pressure=1e6, tone_hz=f,
                           tone_pa=0.0 if f is None else _pa(level, f), noise_pa=noise))
        phases.append(dict(dur=0.4, speed=v, pressure=0.0, noise_pa=0.002))
    rec = tmp_path / "run.mcap"
    n = rostools.node(DOMAIN_LIVE, ["--params-file", str(params), "--record", str(rec)])
    try:
        out = rostools.run_driver("mic", n.env, json.dumps(dict(phases=phases, pa_per_fs=PA_PER_FS,
                                                                tail=2.5)))
    finally:
        n.stop()
    assert n.proc.returncode == 0, n.text()
    frames = out["measured"]
    assert frames and all(f["calibrated"] for f in frames)
    f_pred = stability.operating_point(ModelParams(), SLOW, 100.0).freq_hz
    for i, (v, f, level, _noise, _o) in enumerate(APPLICATIONS):
        inside = _in_phase(frames, out["phases"][2 * i])
        span_s = (out["phases"][2 * i][1] - out["phases"][2 * i][0]) * 1e-9 - SETTLE_S
        assert len(inside) >= 20 * span_s - 1, (i, len(inside))          # >= 20 frames/s
        # the prediction in force at each frame's stamp (the risk is assessed at once on a
        # speed step; allow the first frames of a phase the previous phase's)
        pred = [fr["predicted"] for fr in inside[3:]]
        assert all(p == (v < V_CRIT) for p in pred), (i, pred)
        if v < V_CRIT:
            assert all(fr["predicted_freq"] == pytest.approx(f_pred, rel=0.02) for fr in inside[3:])
        if f is None:
            assert not any(fr["squeal"] for fr in inside), i
            continue
        for fr in inside:
            assert fr["level"] == pytest.approx(level, abs=1.0), (i, fr)
            assert fr["freq"] == pytest.approx(f, rel=0.005), (i, fr)
            assert fr["squeal"] == (level >= 70.0)
            assert fr["bands"][0] == 1250.0 and fr["bands"][-1] == 16000.0
        if abs(f - f_pred) / f_pred > 0.03:
            assert all(fr["mode"] == "" for fr in inside)
    # the scorecard: one outcome per application
    card = _status(out["diag"], "prediction vs measurement")[-1]["values"]
    expected = {}
    for *_x, o in APPLICATIONS:
        expected[o] = expected.get(o, 0) + 1
    assert {k: int(card[k]) for k in ("hit", "miss", "false_alarm", "silent")} == \
        {k: expected.get(k, 0) for k in ("hit", "miss", "false_alarm", "silent")}, card
    end = out["phases"][-1][1]
    mic = [s for d in out["diag"] if d["stamp"] <= end - 0.2e9
           for name, s in d["status"].items() if name.endswith("microphone")][-1]
    assert mic["level"] == 0, mic
    assert mic["values"]["calibrated"] == "True" and int(mic["values"]["dropped"]) == 0
    # the node's recording holds the microphone (and its calibration, as a parameter):
    # analyze --measured scores it offline with the recorded risk, to the same outcomes
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-m", "brake_squeal.cli", "analyze", str(rec), "--measured",
                        "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["calibrated"] and res["mic_pa_per_full_scale"] == PA_PER_FS
    assert [a["outcome"] for a in res["applications"]] == [o for *_x, o in APPLICATIONS], res["applications"]
    for a, (_v, f, level, _n, _o) in zip(res["applications"], APPLICATIONS):
        if level is not None and level >= 70.0:
            assert a["measured_level_dba"] == pytest.approx(level, abs=1.0)
            assert a["measured_freq_hz"] == pytest.approx(f, rel=0.005)


def test_tone_at_the_modes_frequency_matches_the_mode(tmp_path):
    from brake_squeal import stability
    from brake_squeal.params import ModelParams
    f_pred = stability.operating_point(ModelParams(), FAST, 100.0).freq_hz
    # the tone on the second of two interleaved channels, the first silent
    params = _params(tmp_path, "mic.yaml", mic_pa_per_full_scale=PA_PER_FS, mic_channel=1)
    # a tone at the mode's predicted frequency (A-weighting there: -1.8 dB within 0.5 dB
    # between 6.3 and 8 kHz; the level check is not the point here)
    amp = P_REF * 10.0 ** (80.0 / 20.0)
    n = rostools.node(DOMAIN_LIVE, ["--params-file", str(params)])
    try:
        out = rostools.run_driver("mic", n.env, json.dumps(dict(phases=[
            dict(dur=1.0, speed=FAST, pressure=1e6, tone_hz=f_pred, tone_pa=amp, rate=44100,
                 format="F32LE", channels=2, channel=1)], pa_per_fs=PA_PER_FS, tail=0.5)))
    finally:
        n.stop()
    inside = _in_phase(out["measured"], out["phases"][0])
    assert inside and all(fr["mode"] == "mode" for fr in inside), inside[:3]
    assert all(fr["freq"] == pytest.approx(f_pred, rel=0.005) for fr in inside)


def test_diagnostics_bad_format_low_rate_uncalibrated_and_stale(tmp_path):
    params = _params(tmp_path, "uncal.yaml", input_timeout=0.5, diagnostic_period=0.2,
                     temperature_timeout=0.8, mu_s_temperature_c=[50.0, 300.0],
                     mu_s_table=[0.42, 0.50])
    phases = [dict(dur=1.2, coding="mp3", tone_hz=1000.0, tone_pa=0.2),
              dict(dur=1.2, rate=16000, tone_hz=1000.0, tone_pa=0.2, temperature=175.0),
              dict(dur=1.2, rate=48000, tone_hz=1000.0, tone_pa=0.2, temperature=300.0),
              dict(dur=1.5, audio=False)]
    n = rostools.node(DOMAIN_DIAG, ["--params-file", str(params)])
    try:
        out = rostools.run_driver("mic", n.env, json.dumps(dict(phases=phases, tail=0.3)))
    finally:
        n.stop()
    assert n.proc.returncode == 0, n.text()
    mic = [(d["stamp"], s) for d in out["diag"] for name, s in d["status"].items()
           if name.endswith("microphone")]

    def during(k):
        a, b = out["phases"][k]
        return [s for st, s in mic if a + 0.5e9 <= st <= b]
    bad = during(0)
    assert bad and all(s["level"] == 2 and "format:=wave" in s["message"] for s in bad), bad[:2]
    low = during(1)
    assert low and all(s["level"] == 1 and "8 kHz" in s["message"] for s in low), low[:2]
    good = during(2)
    assert good and all(s["level"] == 1 and "uncalibrated" in s["message"] for s in good), good[:2]
    stale = during(3)
    assert stale and stale[-1]["level"] == 3 and "stopped" in stale[-1]["message"], stale[-1:]
    # uncalibrated frames say so
    assert out["measured"] and not any(f["calibrated"] for f in out["measured"])
    # the temperature table: mu_s of the brake temperature, the last value held when stale
    temp = [(d["stamp"], s) for d in out["diag"] for name, s in d["status"].items()
            if name.endswith("input /brake/temperature")]

    def temp_during(k, settle=0.5e9):
        a, b = out["phases"][k]
        return [s for st, s in temp if a + settle <= st <= b]
    # (no sample yet: temperature_c, 20 degC, below the table: its first value)
    assert all(float(s["values"]["mu_s [-]"]) == pytest.approx(0.42) for s in temp_during(0))
    assert all(float(s["values"]["mu_s [-]"]) == pytest.approx(0.46) for s in temp_during(1))
    assert all(float(s["values"]["mu_s [-]"]) == pytest.approx(0.50) for s in temp_during(2))
    late = temp_during(3, settle=1.0e9)
    assert late and all(s["level"] == 1 and "STALE" in s["message"] for s in late), late[:1]
    assert float(late[-1]["values"]["mu_s [-]"]) == pytest.approx(0.50)
