"""Noise-matrix results: the record of one application, the summary and the report files.

Owns: the result record format (:data:`RECORD_KEYS`, :data:`MODE_KEYS`), the
squeal criterion's default (:data:`MIN_SQUEAL_S`), the brake-on rule's floor and blip
(:data:`PRESSURE_FLOOR_PA`, :data:`MIN_BLIP_S`), the vibration level
(:func:`level_db`), the 1/3-octave bands of dyno reports (:data:`BANDS`,
:func:`band_index`), the dominant frequency of a power spectrum
(:func:`dominant_frequency`), :func:`summarize` (the ``--json`` object of
``brake-squeal matrix``) and :func:`write_report` (``matrix.json``,
``applications.csv``, the plots). Records come from the virtual dynamometer
(:func:`brake_squeal.batch.dyno.run_matrix`) or from anything else that has
applications and squeal flags (a rig recording): this module does not care.
May import: ``plots`` (inside :func:`write_report`), numpy, the standard library;
no ROS, no MCAP, no subpackage.

A record is a dict::

    {"section": str, "index": int, "kind": "drag" | "decel",
     "speed": float,        # m/s at the friction radius, at the start
     "speed_to": float,     # m/s at the end (a drag: = speed)
     "pressure": float,     # Pa
     "temperature": float or None,   # degC (None or NaN: not given)
     "squeal": bool,        # squeal flag raised for >= min_squeal_s
     "squeal_s": float,     # s the flag was raised
     "freq_hz": float or None,       # dominant frequency of Y' while flagged (None: no squeal)
     "peak_y_dot": float,   # max |Y'| over the application, m/s
     "level_db": float or None,      # 20 log10(peak_y_dot / 1e-3 m/s)
     "modes": [{"name", "squeal", "squeal_s", "freq_hz", "peak_y_dot"}, ...]}

The level is a **vibration level of the model's pad velocity**, in dB re
1e-3 m/s: not a sound pressure level (the model has no acoustics).

Occurrence, as in dyno reports: the percentage of **all** applications that
squeal (overall, per cell of the matrix, per section), and per 1/3-octave band
the percentage of all applications whose squeal frequency lies in that band.
Bands are the base-10 ones (IEC 61260): exact centres ``10^(n/10)`` Hz for
n = 31 ... 42 (nominal 1250 ... 16000 Hz), edges at centre * 10^(+-1/20); a
frequency on an edge belongs to the upper band.
"""

import csv
import json
import math
from pathlib import Path

import numpy as np

__all__ = ["MIN_SQUEAL_S", "PRESSURE_FLOOR_PA", "MIN_BLIP_S", "LEVEL_REF_M_S", "RECORD_KEYS", "MODE_KEYS", "BANDS", "NOMINAL_CENTERS_HZ",
           "band_edges", "band_index", "level_db", "dominant_frequency", "summarize",
           "write_report", "json_safe", "CSV_COLUMNS", "REPORT_FILES"]

#: An application squeals when the squeal flag is raised for at least this long [s].
MIN_SQUEAL_S = 0.05
#: Pressure below this is never "brake on" [Pa] (0.1 bar; 1 N at the default 1e-4 N/Pa): the
#: segmentation of a recording (``bag.applications``) and the node's live scorecard.
PRESSURE_FLOOR_PA = 1.0e4
#: Releases and applications shorter than this are dropouts and blips [s].
MIN_BLIP_S = 0.1
#: Reference of :func:`level_db` [m/s].
LEVEL_REF_M_S = 1e-3
#: Keys of a result record, in order.
RECORD_KEYS = ("section", "index", "kind", "speed", "speed_to", "pressure", "temperature", "squeal",
               "squeal_s", "freq_hz", "peak_y_dot", "level_db", "modes")
#: Keys of a record's per-mode entries.
MODE_KEYS = ("name", "squeal", "squeal_s", "freq_hz", "peak_y_dot")
#: Nominal centre frequencies of the 1/3-octave bands 1.25-16 kHz [Hz].
NOMINAL_CENTERS_HZ = (1250, 1600, 2000, 2500, 3150, 4000, 5000, 6300, 8000, 10000, 12500, 16000)
_BAND_N = tuple(range(31, 43))
#: Columns of ``applications.csv``.
CSV_COLUMNS = ("section", "index", "kind", "speed", "speed_to", "pressure", "temperature", "squeal",
               "squeal_s", "freq_hz", "peak_y_dot", "level_db", "modes")
#: Files of the report (besides ``matrix.json`` and ``applications.csv``).
REPORT_FILES = ("occurrence_matrix.png", "occurrence_by_band.png", "frequency_vs_speed.png",
                "sections.png")


def band_edges():
    """Edges of the bands [Hz]: ``10^((2n - 1)/20)`` for n = 31 ... 43 (13 values).

    Returns
    -------
    ndarray, shape (13,)
        Band k is ``[edges[k], edges[k + 1])``; one expression for each edge, so the
        upper edge of a band is exactly the lower edge of the next.
    """
    return np.array([10.0 ** ((2 * n - 1) / 20.0) for n in _BAND_N + (_BAND_N[-1] + 1,)])


#: The bands: ``(lower edge, upper edge, exact centre, nominal centre)`` [Hz].
BANDS = tuple((float(lo), float(hi), 10.0 ** (n / 10.0), nom)
              for lo, hi, n, nom in zip(band_edges()[:-1], band_edges()[1:], _BAND_N,
                                        NOMINAL_CENTERS_HZ))
_EDGES = band_edges()


def band_index(freq_hz):
    """Index into :data:`BANDS` of ``freq_hz`` (half-open bands: an edge goes up), or None.

    Parameters
    ----------
    freq_hz : float or None

    Returns
    -------
    int or None
        None outside 1.25-16 kHz (below the lower edge of the 1250 Hz band or at /
        above the upper edge of the 16 kHz band), or for None / NaN.
    """
    if freq_hz is None or not math.isfinite(freq_hz):
        return None
    k = int(np.searchsorted(_EDGES, float(freq_hz), side="right")) - 1
    return k if 0 <= k < len(BANDS) else None


def level_db(peak_y_dot):
    """Vibration level of a pad-velocity peak: ``20 log10(peak / 1e-3 m/s)`` [dB].

    Not a sound pressure level: the model has no acoustics.

    Parameters
    ----------
    peak_y_dot : float
        [m/s], >= 0.

    Returns
    -------
    float
        -inf for 0.
    """
    peak = abs(float(peak_y_dot))
    return -math.inf if peak == 0.0 else 20.0 * math.log10(peak / LEVEL_REF_M_S)


def dominant_frequency(psd, sample_rate_hz, n_fft, min_bin=2):
    """Peak frequency of a one-sided power spectrum, parabolic on log power [Hz].

    Parameters
    ----------
    psd : ndarray, shape (n_fft // 2 + 1,)
        Power per bin (any scale), e.g. summed ``|rfft|^2`` of Hann-windowed segments.
    sample_rate_hz : float
    n_fft : int
    min_bin : int
        Bins below it are ignored (DC and the static deflection's drift).

    Returns
    -------
    float or None
        None when the spectrum holds no power.
    """
    psd = np.asarray(psd, dtype=float)
    if psd.size <= min_bin or not np.any(psd[min_bin:] > 0.0):
        return None
    k = int(np.argmax(psd[min_bin:])) + min_bin
    delta = 0.0
    if 0 < k < psd.size - 1 and psd[k - 1] > 0.0 and psd[k + 1] > 0.0:
        a, b, c = np.log(psd[k - 1]), np.log(psd[k]), np.log(psd[k + 1])
        den = a - 2.0 * b + c
        if den < 0.0:
            delta = float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))
    return float((k + delta) * sample_rate_hz / n_fft)


def _temp(x):
    """A record's temperature as float or None (None and NaN: not given)."""
    if x is None:
        return None
    x = float(x)
    return None if math.isnan(x) else x


def _finite(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _pct(n, total):
    return 100.0 * n / total if total else 0.0


def _sort_key(x):
    return (-math.inf,) if x is None else (float(x),)


def _matrix(results):
    """Occurrence per (temperature, pressure, start speed) cell of ``results``."""
    speeds = sorted({float(r["speed"]) for r in results})
    pressures = sorted({float(r["pressure"]) for r in results})
    temps = sorted({_temp(r.get("temperature")) for r in results}, key=_sort_key)
    si = {v: i for i, v in enumerate(speeds)}
    pi = {v: i for i, v in enumerate(pressures)}
    ti = {v: i for i, v in enumerate(temps)}
    count = np.zeros((len(temps), len(pressures), len(speeds)), dtype=int)
    sq = np.zeros_like(count)
    for r in results:
        idx = (ti[_temp(r.get("temperature"))], pi[float(r["pressure"])], si[float(r["speed"])])
        count[idx] += 1
        sq[idx] += bool(r.get("squeal"))
    percent = [[[None if count[t, p, s] == 0 else _pct(int(sq[t, p, s]), int(count[t, p, s]))
                 for s in range(len(speeds))] for p in range(len(pressures))]
               for t in range(len(temps))]
    return {"speeds": speeds, "pressures": pressures, "temperatures": temps, "percent": percent,
            "count": count.tolist(), "squealing": sq.tolist()}


def summarize(results, wall_s=None):
    """The summary of a matrix run (the ``--json`` object of ``brake-squeal matrix``).

    Parameters
    ----------
    results : sequence of dict
        Result records (see the module docstring), in schedule order.
    wall_s : float, optional
        Wall time of the run [s].

    Returns
    -------
    dict
        ``applications``, ``squealing``, ``occurrence_percent``;
        ``by_band``: one entry per 1/3-octave band ``{"band_hz": [lo, hi],
        "center_hz" (nominal), "center_exact_hz", "count", "percent"}`` (percent of
        all applications), and ``outside_bands`` (squealing applications whose
        frequency is outside 1.25-16 kHz or unknown); ``matrix``: ``speeds``,
        ``pressures``, ``temperatures`` (sorted; ``None`` = not given) and
        ``percent[t][p][s]``, ``count[t][p][s]`` and ``squealing[t][p][s]``
        (percent of the cell's applications that squeal; None for an empty cell);
        a cell is keyed by the start speed; ``matrix_by_kind``: the same per kind
        (``drag``, ``decel``), each with its own speeds and pressures; ``by_section``: ``{"section",
        "applications", "squealing", "percent"}`` in order of appearance;
        ``by_mode``: per mode name ``{"name", "squealing", "percent"}``; ``diverged``:
        records marked ``diverged``; ``results``:
        every record's ``section, index, kind, speed, speed_to, pressure, temperature,
        squeal, squeal_s, freq_hz, peak_y_dot, level_db``; ``wall_s``.
    """
    results = list(results)
    n = len(results)
    squealing = [r for r in results if r.get("squeal")]
    by_band, outside = _by_band(squealing, n)

    matrix = _matrix(results)
    kinds = sorted({r.get("kind") or "" for r in results})
    by_kind = {k: _matrix([r for r in results if (r.get("kind") or "") == k]) for k in kinds}

    sections = {}
    for r in results:
        e = sections.setdefault(r["section"], [0, 0])
        e[0] += 1
        e[1] += bool(r.get("squeal"))
    modes = {}
    for r in results:
        for m in r.get("modes") or ():
            modes.setdefault(m["name"], 0)
            modes[m["name"]] += bool(m.get("squeal"))
    slim = [_slim(r) for r in results]
    out = {
        "applications": n,
        "squealing": len(squealing),
        "occurrence_percent": _pct(len(squealing), n),
        "by_band": by_band,
        "outside_bands": outside,
        "matrix": matrix,
        "matrix_by_kind": by_kind,
        "by_section": [{"section": s, "applications": a, "squealing": q, "percent": _pct(q, a)}
                       for s, (a, q) in sections.items()],
        "by_mode": [{"name": k, "squealing": v, "percent": _pct(v, n)} for k, v in modes.items()],
        "diverged": sum(bool(r.get("diverged")) for r in results),
        "results": slim,
        "wall_s": None if wall_s is None else float(wall_s),
    }
    return out



def _by_band(squealing, n):
    """(per 1/3-octave band its count and percent of all ``n`` applications, the count of
    squealing applications outside the bands or without a frequency)."""
    bands = [0] * len(BANDS)
    outside = 0
    for r in squealing:
        k = band_index(r.get("freq_hz"))
        if k is None:
            outside += 1
        else:
            bands[k] += 1
    return [{"band_hz": [lo, hi], "center_hz": float(nom), "center_exact_hz": c,
             "count": bands[k], "percent": _pct(bands[k], n)}
            for k, (lo, hi, c, nom) in enumerate(BANDS)], outside


#: The keys of a record in a summary's ``results``.
_SLIM_KEYS = ("section", "index", "kind", "speed", "speed_to", "pressure", "temperature", "squeal",
              "squeal_s", "freq_hz", "peak_y_dot", "level_db")


def _slim(r):
    """A record's summary entry (:data:`_SLIM_KEYS`; non-finite numbers as None)."""
    row = {k: r.get(k) for k in _SLIM_KEYS}
    row["temperature"] = _temp(row["temperature"])
    row["squeal"] = bool(row["squeal"])
    for k in ("freq_hz", "level_db", "peak_y_dot", "squeal_s"):
        row[k] = _finite(row[k])
    return row


def _csv_value(x):
    if x is None:
        return ""
    if isinstance(x, bool):
        return "1" if x else "0"
    if isinstance(x, float):
        return "" if not math.isfinite(x) else repr(x)
    return str(x)


def _modes_cell(modes):
    """``name:freq`` of the squealing modes, ``;``-separated (empty: none squeals)."""
    parts = []
    for m in modes or ():
        if m.get("squeal"):
            f = _finite(m.get("freq_hz"))
            parts.append(f"{m['name']}:{'' if f is None else format(f, '.1f')}")
    return ";".join(parts)


def json_safe(o):
    """``o`` with non-finite floats as None and numpy scalars as Python numbers (strict JSON)."""
    if isinstance(o, dict):
        return {k: json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def write_report(out_dir, summary, results, extra=None):
    """Write the report of a matrix run into ``out_dir``.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Created if needed.
    summary : dict
        From :func:`summarize`.
    results : sequence of dict
        The full records (``applications.csv`` has one row per record).
    extra : mapping, optional
        Added to ``matrix.json`` (e.g. the schedule name, the parameters).

    Returns
    -------
    list of Path
        ``matrix.json``, ``applications.csv`` and the plots (:data:`REPORT_FILES`).
    """
    from brake_squeal import plots
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = dict(summary)
    doc["results"] = [dict(r) for r in results]
    if extra:
        doc.update(extra)
    paths = [out / "matrix.json"]
    paths[0].write_text(json.dumps(json_safe(doc), indent=1, allow_nan=False))
    csv_path = out / "applications.csv"
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r in results:
            row = dict(r)
            row["temperature"] = _temp(row.get("temperature"))
            row["modes"] = _modes_cell(r.get("modes"))
            w.writerow([_csv_value(row.get(k)) for k in CSV_COLUMNS])
    paths.append(csv_path)
    paths.append(plots.plot_occurrence_matrix(summary, out / REPORT_FILES[0]))
    paths.append(plots.plot_band_occurrence(summary, out / REPORT_FILES[1]))
    paths.append(plots.plot_frequency_vs_speed(results, out / REPORT_FILES[2]))
    paths.append(plots.plot_section_occurrence(summary, out / REPORT_FILES[3]))
    return paths
