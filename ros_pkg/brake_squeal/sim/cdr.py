"""CDR fast paths for the node's hot topics (pure ``struct``, no ROS).

Owns: packing the outputs (VibrationState, SquealRisk, Bool, MeasuredNoise) and the
bench's and the virtual rig's inputs, and parsing the inputs (FluidPressure, JointState,
Temperature, audio_common's AudioDataStamped and AudioInfo), as serialized CDR; and
:func:`pack_states`, the VibrationStates of many steps at once, and :func:`uniform_f64`, the
stamps and values of many inputs at once (``resimulate``).
May import: nothing of the package (``struct``; numpy in :func:`pack_states` and
:func:`uniform_f64` only).

rclpy's Python <-> C message conversion costs 15-25 us per message; at 2 kHz of
input and 1 kHz of output that alone would eat the CPU budget. The hot topics
are therefore taken and published as serialized CDR (XCDR1 little endian, the
RMW default), with a checked fallback to a full decoder for anything
unexpected. ``resimulate`` parses recorded inputs with the same functions, so
offline runs see exactly what the node saw. tests/test_node.py checks them
against rclpy.serialization.
"""

import functools
import struct

__all__ = ["pack_vibration", "pack_squeal_risk", "pack_state", "pack_states", "pack_risk", "pack_bool", "pack_fluid_pressure",
           "pack_joint_state", "parse_fluid_pressure", "fluid_pressure_offset", "parse_joint_state",
           "joint_state_layout", "uniform_f64", "pack_temperature",
           "parse_temperature", "pack_audio_data_stamped", "parse_audio_data_stamped", "pack_audio_info",
           "parse_audio_info", "pack_measured_noise", "MEASURED_FLOAT_FIELDS", "CdrError"]

#: What a malformed payload raises.
CdrError = (ValueError, struct.error, UnicodeError)
_CDR_LE = b"\x00\x01\x00\x00"
_HDR = struct.Struct("<iII")                      # stamp.sec, stamp.nanosec, len(frame_id)
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
#: VibrationState with an empty frame_id: header, 11 float64 (aligned to 8).
_VIB = struct.Struct("<4siII1s3x11d")
#: FluidPressure with an empty frame_id: header, fluid_pressure, variance.
_FP = struct.Struct("<4siII1s3x2d")


def _pad(out, n):
    """Pad ``out`` (bytearray, with the 4-byte encapsulation header) to CDR alignment ``n``."""
    out += b"\x00" * ((-(len(out) - 4)) % n)


def _f64_array(out, values):
    _pad(out, 4)
    out += _U32.pack(len(values))
    if values:
        _pad(out, 8)
        out += struct.pack(f"<{len(values)}d", *values)


def _u8_array(out, values):
    _pad(out, 4)
    out += _U32.pack(len(values)) + bytes(map(int, values))


def _string_array(out, names):
    out += _string_array_bytes(tuple(names), (len(out) - 4) % 4)


@functools.lru_cache(maxsize=64)
def _string_array_bytes(names, phase):
    """The CDR of the string sequence ``names`` appended at an offset ``phase`` (mod 4) past
    the encapsulation header, padding included (a bank's mode names: the same every report)."""
    out = bytearray(b"\x00" * (4 + phase))
    _pad(out, 4)
    out += _U32.pack(len(names))
    for nm in names:
        nb = nm.encode("utf-8", "surrogatepass") + b"\x00"
        _pad(out, 4)
        out += _U32.pack(len(nb)) + nb
    return bytes(out[4 + phase:])


def pack_vibration(sec, nanosec, values, mode_values=((), (), ())):
    """Serialized VibrationState (empty frame_id).

    ``values`` = the 11 float64 fields in order, ``mode_values`` = the three
    float64[] per-mode arrays (``mode_y_dot``, ``mode_y_dot_peak``,
    ``mode_dominant_freq_hz``), one entry per mode.
    """
    n = len(mode_values[0])
    if n and len(mode_values[1]) == n and len(mode_values[2]) == n:
        return _vib_struct(n).pack(_CDR_LE, sec, nanosec, 1, b"\x00", *values,
                                   n, *mode_values[0], n, *mode_values[1], n, *mode_values[2])
    out = bytearray(_VIB.pack(_CDR_LE, sec, nanosec, 1, b"\x00", *values))
    for arr in mode_values:
        _f64_array(out, arr)
    return bytes(out)


@functools.lru_cache(maxsize=64)
def _vib_struct(n):
    """VibrationState with an empty frame_id and three float64[n] arrays (n >= 1): after the
    11 doubles (8-aligned), each array is a uint32 count, 4 bytes of padding, n doubles."""
    return struct.Struct("<4siII1s3x11d" + f"I4x{n}d" * 3)


#: SquealRisk with an empty frame_id: header, squeal, level, 7 float64, reason length.
_RISK = struct.Struct("<4siII1sBBx7dI")


def pack_squeal_risk(sec, nanosec, squeal, level, values, reason,
                     mode_arrays=((), (), (), (), (), (), ())):
    """Serialized SquealRisk (empty frame_id); ``values`` = its 7 float64 fields in order.

    ``mode_arrays`` = the per-mode arrays in message order: ``mode_names``
    (str), ``mode_level`` (int), ``mode_squeal`` (bool), then the four float64
    arrays. Deterministic bytes (rclpy leaves padding bytes uninitialised), so
    offline re-simulations compare equal byte for byte.
    """
    rb = reason.encode("utf-8") + b"\x00"
    out = bytearray(_RISK.pack(_CDR_LE, sec, nanosec, 1, b"\x00", bool(squeal), int(level),
                               *values, len(rb)) + rb)
    names, levels, flags, *floats = mode_arrays
    _string_array(out, names)
    _u8_array(out, levels)
    _u8_array(out, flags)
    for arr in floats:
        _f64_array(out, arr)
    return bytes(out)


def pack_bool(flag):
    """Serialized std_msgs/Bool."""
    return _CDR_LE + (b"\x01" if flag else b"\x00")


def pack_fluid_pressure(sec, nanosec, pressure, variance=0.0):
    """Serialized sensor_msgs/FluidPressure with an empty frame_id."""
    return _FP.pack(_CDR_LE, sec, nanosec, 1, b"\x00", pressure, variance)


def pack_joint_state(sec, nanosec, name, velocity):
    """Serialized sensor_msgs/JointState with empty position and effort, empty frame_id.

    ``name`` and ``velocity`` [rad/s] are one joint (str, float) or sequences of
    any lengths (the engine must cope with mismatched arrays too). One joint takes a
    fast path: the message of that name, packed once, with the stamp and velocity patched
    in (the same bytes).
    """
    if isinstance(name, str) and isinstance(velocity, float):
        template, off = _joint_state_template(name)
        out = bytearray(template)
        _STAMP.pack_into(out, 4, sec, nanosec)
        _F64.pack_into(out, off, velocity)
        return bytes(out)
    return _pack_joint_state(sec, nanosec, name, velocity)


_STAMP = struct.Struct("<iI")


@functools.lru_cache(maxsize=64)
def _joint_state_template(name):
    """(bytes of a one-joint JointState named ``name`` at stamp 0 and velocity 0, offset of
    the velocity: the last float64, before effort's count)."""
    template = _pack_joint_state(0, 0, name, 0.0)
    return template, len(template) - 12


def _pack_joint_state(sec, nanosec, name, velocity):
    names = [name] if isinstance(name, str) else list(name)
    vel = [velocity] if isinstance(velocity, (int, float)) else list(velocity)
    out = bytearray(_CDR_LE + _HDR.pack(sec, nanosec, 1) + b"\x00")
    _string_array(out, names)
    _f64_array(out, ())          # position: empty
    _f64_array(out, vel)         # velocity
    _f64_array(out, ())          # effort: empty
    return bytes(out)


def _align(off, n):
    # CDR alignment is relative to the payload after the 4-byte encapsulation header
    return 4 + ((off - 4 + n - 1) & ~(n - 1))


def _parse_header(b):
    if len(b) < 16 or b[0] != 0 or b[1] != 1:
        raise ValueError("not CDR little endian")
    sec, nsec, slen = _HDR.unpack_from(b, 4)
    return sec * 1_000_000_000 + nsec, 16 + slen


def _parse_stamped_f64(b, what):
    """(stamp [ns], the first float64) of a header + two float64 message (FluidPressure,
    Temperature: value, variance)."""
    if len(b) < 16 or b[0] != 0 or b[1] != 1:            # (_parse_header, inlined: hot)
        raise ValueError("not CDR little endian")
    sec, nsec, slen = _HDR.unpack_from(b, 4)
    off = 4 + ((19 + slen) & ~7)                          # _align(16 + slen, 8)
    if off + 16 > len(b):
        raise ValueError(f"truncated {what}")
    return sec * 1_000_000_000 + nsec, _F64.unpack_from(b, off)[0]


def parse_fluid_pressure(b):
    """(stamp [ns], fluid_pressure [Pa]) from serialized sensor_msgs/FluidPressure."""
    return _parse_stamped_f64(b, "FluidPressure")


def fluid_pressure_offset(b):
    """Offset of a serialized FluidPressure's ``fluid_pressure`` (``variance`` follows it);
    raises CdrError as :func:`parse_fluid_pressure`."""
    parse_fluid_pressure(b)
    return 4 + ((19 + _HDR.unpack_from(b, 4)[2]) & ~7)


def _f64_seq(b, off):
    off = _align(off, 4)
    n = _U32.unpack_from(b, off)[0]
    off += 4
    if n:
        off = _align(off, 8)
    end = off + 8 * n
    if end > len(b):
        raise ValueError("truncated sequence")
    return off, n, end


#: The layout of the last JointState :func:`joint_state_layout` parsed in full, with and
#: without names (a source publishes the same joints every time: each next payload is
#: checked against it in a few byte compares, ~1 us, where the full parse takes ~6 us).
_last_layout = {True: None, False: None}


def joint_state_layout(b, want_names):
    """Where a serialized sensor_msgs/JointState's arrays are.

    Parameters
    ----------
    b : bytes
        Serialized JointState (CDR little endian).
    want_names : bool
        Decode the joint names (else only their count).

    Returns
    -------
    (int, list of str or int, tuple of (int, int))
        Stamp [ns], the names (or their count), and the (offset, length) of the position,
        velocity and effort float64 arrays in ``b``.

    Raises
    ------
    CdrError
        Not a JointState the fast path takes (big endian, truncated).
    """
    size = len(b)
    if size < 16 or b[0] != 0 or b[1] != 1:
        raise ValueError("not CDR little endian")
    sec, nsec, slen = _HDR.unpack_from(b, 4)
    last = _last_layout[want_names]
    if last is not None and last[0] == size and b[12:last[1]] == last[2] and \
            b[last[3]:last[3] + 4] == last[4] and b[last[5]:last[5] + 4] == last[6]:
        # laid out as the last one (frame_id, names, the three counts): its offsets
        return sec * 1_000_000_000 + nsec, (list(last[7]) if want_names else last[7]), last[8]
    off = (19 + slen) & ~3                   # (CDR alignment: relative to offset 4; 4 | 4)
    n = _U32.unpack_from(b, off)[0]
    off += 4
    names = [] if want_names else None
    u32 = _U32.unpack_from
    for _ in range(n):
        off = (off + 3) & ~3
        ln = u32(b, off)[0]
        off += 4
        if want_names:
            names.append(b[off:off + ln - 1].decode("utf-8", "replace"))
        off += ln
        if off > size:
            raise ValueError("truncated name")
    arrays, counts = [], []
    for _k in range(3):                      # position, velocity, effort: float64[]
        off = (off + 3) & ~3
        if off + 4 > size:
            raise struct.error("truncated sequence")
        count_at = off
        m = u32(b, off)[0]
        off += 4
        if m:
            off = 4 + ((off + 3) & ~7)       # 8-aligned relative to offset 4
        arrays.append((off, m))
        counts.append(count_at)
        off += 8 * m
        if off > size:   # rclpy/RMW buffers may carry trailing padding, never less
            raise ValueError("truncated sequence")
    arrays = tuple(arrays)
    # what the next payload must repeat to have this layout: the bytes from the frame_id's
    # length to the position count's end, and the velocity and effort counts
    keep = tuple(names) if want_names else n
    _last_layout[want_names] = (size, counts[0] + 4, bytes(b[12:counts[0] + 4]),
                                counts[1], bytes(b[counts[1]:counts[1] + 4]),
                                counts[2], bytes(b[counts[2]:counts[2] + 4]),
                                keep, arrays)
    return sec * 1_000_000_000 + nsec, (names if want_names else n), arrays


def parse_joint_state(b, want_names):
    """(stamp [ns], names or their count, velocity tuple [rad/s]) from serialized
    sensor_msgs/JointState (:func:`joint_state_layout`)."""
    stamp, names, arrays = joint_state_layout(b, want_names)
    vo, nv = arrays[1]
    if nv == 1:                              # one joint (the wheel): no format string to build
        vel = _F64.unpack_from(b, vo)
    else:
        vel = struct.unpack_from(f"<{nv}d", b, vo) if nv else ()
    return stamp, names, vel


def uniform_f64(raws, regions, column):
    """The stamps and one float64 of many payloads laid out as the first, in one pass.

    The payloads qualify when every one has the first's length and its bytes outside the
    header stamp (bytes 4-12) and the float64 ``regions``: then each parses as the first,
    with its own stamp and values (what the scalar parsers give, exactly).

    Parameters
    ----------
    raws : sequence of bytes, length m >= 1
        Serialized messages.
    regions : sequence of (int, int)
        (offset, count) of the float64 arrays in the first payload that may differ.
    column : int
        Offset of the float64 to return.

    Returns
    -------
    (ndarray of int64, shape (m,), ndarray of float64, shape (m,)) or None
        Stamps [ns] and the values at ``column``; None when the payloads do not qualify.
    """
    import numpy as np
    size = len(raws[0])
    if size < 16 or any(len(r) != size for r in raws):
        return None
    buf = b"".join(raws)
    a = np.frombuffer(buf, np.uint8).reshape(len(raws), size)
    fixed = np.ones(size, bool)
    fixed[4:12] = False
    for off, n in regions:
        fixed[off:off + 8 * n] = False
    if len(raws) > 1 and not (a[1:, fixed] == a[0, fixed]).all():
        return None
    rec = np.frombuffer(buf, np.dtype({"names": ["sec", "nsec", "v"], "formats": ["<i4", "<u4", "<f8"],
                                       "offsets": [4, 8, column], "itemsize": size}))
    stamps = rec["sec"].astype(np.int64) * 1_000_000_000 + rec["nsec"].astype(np.int64)
    return stamps, rec["v"].astype(np.float64)


def pack_state(stamp_ns, values, mode_values=((), (), ())):
    """Serialized VibrationState at ``stamp_ns`` [ns]; ``values`` = the 11
    :data:`~brake_squeal.sim.messages.VIBRATION_FIELDS` in order, ``mode_values``
    the :data:`~brake_squeal.sim.messages.VIBRATION_MODE_FIELDS`."""
    return pack_vibration(stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000, values, mode_values)


def pack_states(stamps_ns, values, mode_values):
    """:func:`pack_state` of many states at once, the same bytes (one numpy record array in
    the layout of ``_vib_struct(n)``, cut into messages).

    Parameters
    ----------
    stamps_ns : ndarray of int64, shape (m,)
        Stamps [ns].
    values : ndarray, shape (m, 11)
        The VIBRATION_FIELDS of each state.
    mode_values : ndarray, shape (m, 3, n)
        The three per-mode arrays of each state (n >= 1).

    Returns
    -------
    list of bytes
        ``m`` serialized VibrationStates.
    """
    import numpy as np
    m, n = len(stamps_ns), mode_values.shape[2]
    size = _vib_struct(n).size
    a0 = _VIB.size + 8                    # the first array's doubles: after its count and padding
    dtype = np.dtype({"names": ["hdr", "sec", "nsec", "flen", "vals", "n0", "a0", "n1", "a1", "n2",
                                "a2"],
                      "formats": ["V4", "<i4", "<u4", "<u4", ("<f8", 11), "<u4", ("<f8", n), "<u4",
                                  ("<f8", n), "<u4", ("<f8", n)],
                      "offsets": [0, 4, 8, 12, 20, _VIB.size, a0, a0 + 8 * n, a0 + 8 * n + 8,
                                  a0 + 16 * n + 8, a0 + 16 * n + 16],
                      "itemsize": size})
    rec = np.zeros(m, dtype)              # the frame_id's NUL and the padding stay 0
    rec["hdr"] = np.void(_CDR_LE)
    rec["sec"], rec["nsec"] = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
    rec["flen"] = 1
    rec["vals"] = values
    for k in range(3):
        rec[f"n{k}"] = n
        rec[f"a{k}"] = mode_values[:, k, :]
    buf = rec.tobytes()
    return [buf[i:i + size] for i in range(0, m * size, size)]


def pack_risk(report):
    """Serialized SquealRisk of a :class:`~brake_squeal.sim.messages.RiskReport`."""
    sec, nsec = divmod(report.stamp_ns, 1_000_000_000)
    return pack_squeal_risk(sec, nsec, report.squeal, report.level, report.floats(), report.reason,
                            report.mode_arrays())


def pack_temperature(sec, nanosec, temperature_c, variance=0.0):
    """Serialized sensor_msgs/Temperature with an empty frame_id (the layout of FluidPressure:
    header, ``temperature`` [degC], ``variance``)."""
    return pack_fluid_pressure(sec, nanosec, temperature_c, variance)


def parse_temperature(b):
    """(stamp [ns], temperature [degC]) from serialized sensor_msgs/Temperature (the layout of
    FluidPressure)."""
    return _parse_stamped_f64(b, "Temperature")


def pack_audio_data_stamped(sec, nanosec, data, frame_id=""):
    """Serialized audio_common_msgs/AudioDataStamped: header, then ``audio.data`` (uint8[])."""
    fb = frame_id.encode("utf-8") + b"\x00"
    out = bytearray(_CDR_LE + _HDR.pack(sec, nanosec, len(fb)) + fb)
    _pad(out, 4)
    out += _U32.pack(len(data))
    out += data
    return bytes(out)


def parse_audio_data_stamped(b):
    """(stamp [ns], PCM bytes as a memoryview of ``b``) from a serialized AudioDataStamped."""
    stamp, off = _parse_header(b)
    off = _align(off, 4)
    if off + 4 > len(b):
        raise ValueError("truncated AudioDataStamped")
    n = _U32.unpack_from(b, off)[0]
    off += 4
    if off + n > len(b):
        raise ValueError("truncated AudioData")
    return stamp, memoryview(b)[off:off + n]


def _string(out, text):
    tb = text.encode("utf-8") + b"\x00"
    _pad(out, 4)
    out += _U32.pack(len(tb)) + tb


def _parse_string(b, off):
    off = _align(off, 4)
    n = _U32.unpack_from(b, off)[0]
    off += 4
    if n < 1 or off + n > len(b):
        raise ValueError("truncated string")
    return b[off:off + n - 1].decode("utf-8", "replace"), off + n


def pack_audio_info(channels, sample_rate, sample_format, bitrate, coding_format):
    """Serialized audio_common_msgs/AudioInfo (``channels`` uint8, ``sample_rate`` uint32 [Hz],
    ``sample_format`` str, ``bitrate`` uint32 [bit/s], ``coding_format`` str)."""
    out = bytearray(_CDR_LE + bytes((int(channels),)))
    _pad(out, 4)
    out += _U32.pack(int(sample_rate))
    _string(out, sample_format)
    _pad(out, 4)
    out += _U32.pack(int(bitrate))
    _string(out, coding_format)
    return bytes(out)


def parse_audio_info(b):
    """dict(channels, sample_rate, sample_format, bitrate, coding_format) from a serialized
    AudioInfo."""
    if len(b) < 12 or b[0] != 0 or b[1] != 1:
        raise ValueError("not CDR little endian")
    channels = b[4]
    off = _align(5, 4)
    rate = _U32.unpack_from(b, off)[0]
    fmt, off = _parse_string(b, off + 4)
    off = _align(off, 4)
    bitrate = _U32.unpack_from(b, off)[0]
    coding, off = _parse_string(b, off + 4)
    return {"channels": channels, "sample_rate": rate, "sample_format": fmt, "bitrate": bitrate,
            "coding_format": coding}


#: The float64 fields of MeasuredNoise after ``squeal``, in message order.
MEASURED_FLOAT_FIELDS = ("level_dba", "peak_freq_hz", "overall_dba", "threshold_dba", "frame_s")


def pack_measured_noise(stamp_ns, squeal, values, calibrated, clipped, band_center_hz, band_level_dba,
                        mode_name, predicted_squeal, predicted_freq_hz):
    """Serialized brake_squeal_msgs/MeasuredNoise (empty frame_id) at ``stamp_ns`` [ns];
    ``values`` = the :data:`MEASURED_FLOAT_FIELDS` in order."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    out = bytearray(_CDR_LE + _HDR.pack(sec, nsec, 1) + b"\x00" + (b"\x01" if squeal else b"\x00"))
    _pad(out, 8)
    out += struct.pack("<5d", *values)
    out += bytes((bool(calibrated), bool(clipped)))
    _f64_array(out, band_center_hz)
    _f64_array(out, band_level_dba)
    _string(out, mode_name)
    out += b"\x01" if predicted_squeal else b"\x00"
    _pad(out, 8)
    out += _F64.pack(predicted_freq_hz)
    return bytes(out)
