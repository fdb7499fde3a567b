"""The virtual rig: a brake whose truth is a bank of modes, played through a test schedule
as a dynamometer's sensors report it.

Owns: :class:`RigSettings` (microphone, noise, rates, release gaps, seed),
:class:`VirtualRig` (every message of the rig for a span of time --
``step(t_end_ns) -> [(topic key, stamp_ns, CDR bytes)]`` in stamp order -- driven the same
way by the offline recorder and the live publisher), :class:`TruthPad` (the truth bank
integrated through each application from rest, on the microphone's oversampled grid),
:class:`Microphone` (that pad velocity radiated, anti-aliased to the audio rate, with seeded
noise, quantised to S16LE) and :func:`noise_rms_pa` (white noise of an A-weighted level).

May import: the core (acoustics, bank, errors, integrators, pcm, schedule, temperature, validation),
``sim.cdr``, ``sim.config``, ``sim.profiles``, ``sim.topics``; numpy, scipy.signal; no
ROS, no MCAP.

What the rig plays
------------------
The schedule (:mod:`brake_squeal.schedule`) plays as its applications back to back with a
release gap after each (:func:`brake_squeal.sim.profiles.schedule_profile`: pressure 0 while
the speed ramps to the next application's start speed). On the rig's clock ``t`` [s]
(``t = 0`` at ``start_ns``):

* ``pressure`` (FluidPressure [Pa]) and ``wheel`` (JointState, one joint, velocity
  ``omega = v / pad_radius`` [rad/s]) at ``input_rate_hz``, sample ``k`` at ``k / rate``;
* ``temperature`` (Temperature [degC]) at ``temperature_rate_hz``: the application's
  temperature while it is applied, a linear ramp to the next one's over the gap; none is
  published while the schedule gives no temperature (NaN);
* ``audio_info`` (AudioInfo: 1 channel, ``audio_rate_hz``, ``S16LE``, bitrate
  ``16 * rate``, ``wave``) at ``t = 0`` and every ``info_period_s``, like audio_capture;
* ``microphone`` (AudioDataStamped): chunks of ``chunk_samples`` mono S16LE samples,
  chunk ``c`` holding samples ``[c N, (c + 1) N)``, sample ``a`` at ``a / audio_rate_hz``;
  **a chunk is stamped with the time just after its last sample**, ``(c + 1) N / rate``
  (the end of the chunk: the convention of the offline analysis and the node).

Stamps are integer nanoseconds ``start_ns + round(t * 1e9)``; messages of equal stamps
come in the order audio_info, temperature, pressure, wheel, microphone.

The truth
---------
The truth's bank (its ``mu_s`` from its temperature table at the application's
temperature, :meth:`~brake_squeal.temperature.TemperatureTable.bank_at`, as in the noise
matrix) is integrated through each application from rest (the matrix's and the engine's
start: the force step is the perturbation), so an unstable application grows into its
limit cycle and a stable one decays. The integrator is the package's
:class:`~brake_squeal.integrators.BankIntegrator` with its reference step shortened to
``1 / (K * audio_rate_hz)``, ``K = ceil(steps_per_period * f_ref / audio_rate_hz)``
(``K = 6`` for the paper's 7.17 kHz at 40 steps per period and 48 kHz): every step is
one sample of the oversampled pad velocity ``Y'`` (the sum over the modes). The speed is
the one the rig publishes, held from each input sample to the next; the force
``pressure * force_per_pascal`` of the truth's settings. The last ``fade_s`` (10 ms) of
each application is faded out (a raised cosine: the pad released); between applications
the pad is silent.

The microphone hears ``radiation_pa_per_mps * Y'`` [Pa], low-pass filtered (a
linear-phase Kaiser FIR of ``24 K + 1`` taps at ``K * audio_rate_hz``; at 48 kHz: flat to
18 kHz within 0.001 dB, -6 dB at 24 kHz, >= 80 dB down above 30 kHz and >= 83 dB above
32 kHz, so nothing aliases into the J2521 band) and taken every ``K``-th sample; its group delay, about 0.25 ms, is the sound's way to the
microphone. Seeded white Gaussian noise of ``noise_dba`` dB(A) (the A-weighted level over
0 .. rate / 2, :func:`brake_squeal.acoustics.a_weighting_db`: :func:`noise_rms_pa`) is
added, the sum is divided by ``mic_pa_per_full_scale`` (the pressure of a full-scale sample)
and quantised to S16LE (:func:`brake_squeal.pcm.encode`: rounded, saturated; samples at full
scale are counted as clipped). The synthesis runs in blocks of :data:`CHUNKS_PER_BLOCK`
chunks at fixed sample positions, so the bytes depend on the seed and the settings only,
not on how the rig is stepped.
"""

import heapq
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from brake_squeal.acoustics import P_REF_PA, a_weighting_db
from brake_squeal.bank import Bank
from brake_squeal.errors import DivergenceError, ParameterError
from brake_squeal.integrators import BankIntegrator, bank_default_dt
from brake_squeal.pcm import CODING_FORMAT, encode
from brake_squeal.sim.cdr import (pack_audio_data_stamped, pack_audio_info, pack_fluid_pressure,
                                  pack_joint_state, pack_temperature)
from brake_squeal.sim.config import NodeConfig
from brake_squeal.sim.profiles import DEFAULT_GAP_S, MIN_GAP_S, schedule_profile
from brake_squeal.temperature import TemperatureTable
from brake_squeal.validation import check_range

__all__ = ["RigSettings", "VirtualRig", "TruthPad", "Microphone", "noise_rms_pa", "RIG_TOPICS",
           "SAMPLE_FORMAT", "CHUNKS_PER_BLOCK", "oversampling"]

#: The rig's topic keys (:data:`brake_squeal.sim.topics.TOPICS`), in the order of equal stamps.
RIG_TOPICS = ("audio_info", "temperature", "pressure", "wheel", "microphone")
_ORDER = {k: i for i, k in enumerate(RIG_TOPICS)}
#: The microphone's sample format (AudioInfo; the coding is :data:`brake_squeal.pcm.CODING_FORMAT`).
SAMPLE_FORMAT = "S16LE"
#: Audio chunks synthesised together (fixed positions: the bytes do not depend on stepping).
CHUNKS_PER_BLOCK = 8
#: FIR taps per oversampling factor (24 K + 1 taps; 145 at K = 6).
_TAPS_PER_K = 24
_KAISER_BETA = 8.0
#: Oversampled steps integrated per kernel call at most.
_MAX_CALL_STEPS = 16384
_NS = 1_000_000_000


def _check_int(name, value, low, high):
    if isinstance(value, bool) or int(value) != value:
        raise ParameterError(f"{name} must be a whole number, got {value!r}")
    return int(check_range(name, value, low, high))


@dataclass(frozen=True)
class RigSettings:
    """The rig's settings (SI units; see the module docstring).

    Attributes
    ----------
    audio_rate_hz : int
        Microphone sample rate [Hz], 8000 .. 192000.
    noise_dba : float
        A-weighted level of the microphone's background noise [dB(A) re 20 uPa].
    radiation_pa_per_mps : float
        Sound pressure at the microphone per pad normal velocity [Pa s/m].
    mic_pa_per_full_scale : float
        Sound pressure of a full-scale sample [Pa].
    seed : int
        Seed of the noise.
    chunk_samples : int
        Samples per AudioDataStamped.
    input_rate_hz : float
        Rate of pressure and wheel speed [Hz].
    temperature_rate_hz : float
        Rate of the temperature [Hz].
    info_period_s : float
        AudioInfo is sent at the start and every this long [s].
    gap_s : float
        Release gap after each application [s].
    joint : str
        JointState joint name.
    fade_s : float
        Fade-out at the end of each application [s].
    """

    audio_rate_hz: int = 48000
    noise_dba: float = 45.0
    radiation_pa_per_mps: float = 1.0
    mic_pa_per_full_scale: float = 20.0
    seed: int = 0
    chunk_samples: int = 1024
    input_rate_hz: float = 1000.0
    temperature_rate_hz: float = 10.0
    info_period_s: float = 5.0
    gap_s: float = DEFAULT_GAP_S
    joint: str = "wheel"
    fade_s: float = 0.01

    def __post_init__(self):
        object.__setattr__(self, "audio_rate_hz", _check_int("audio_rate_hz", self.audio_rate_hz,
                                                             8000, 192000))
        object.__setattr__(self, "chunk_samples", _check_int("chunk_samples", self.chunk_samples,
                                                             16, 65536))
        object.__setattr__(self, "seed", _check_int("seed", self.seed, 0, 2**63 - 1))
        check_range("noise_dba", self.noise_dba, -20.0, 140.0)
        check_range("radiation_pa_per_mps", self.radiation_pa_per_mps, 0.0, 1e6)
        check_range("mic_pa_per_full_scale", self.mic_pa_per_full_scale, 0.0, 1e6, low_open=True)
        check_range("input_rate_hz", self.input_rate_hz, 1.0, 20000.0)
        check_range("temperature_rate_hz", self.temperature_rate_hz, 0.1, 1000.0)
        check_range("info_period_s", self.info_period_s, 0.1, 3600.0)
        check_range("gap_s", self.gap_s, MIN_GAP_S, 3600.0)
        check_range("fade_s", self.fade_s, 0.0, 1.0)


# ----------------------------------------------------------------------------- noise
def noise_rms_pa(level_dba, sample_rate_hz):
    """RMS [Pa] of white noise, flat over 0 .. ``sample_rate_hz / 2``, whose A-weighted level
    is ``level_dba`` [dB(A) re 20 uPa].

    Parameters
    ----------
    level_dba : float
    sample_rate_hz : float

    Returns
    -------
    float
        ``p_A / sqrt(mean |A(f)|^2)``, the mean over the band (``p_A = 20 uPa * 10^(L/20)``).
    """
    f = np.linspace(0.0, 0.5 * sample_rate_hz, 8193)
    gain = float(np.trapezoid(10.0 ** (a_weighting_db(f) / 10.0), f) / f[-1])
    return P_REF_PA * 10.0 ** (level_dba / 20.0) / math.sqrt(gain)


# ----------------------------------------------------------------------------- the truth
def oversampling(bank, steps_per_period, audio_rate_hz):
    """The factor K: the truth's step is ``1 / (K * audio_rate_hz)``, at least
    ``steps_per_period`` steps per period of its reference mode."""
    return max(1, math.ceil(1.0 / (bank_default_dt(bank, steps_per_period) * audio_rate_hz) - 1e-9))


class TruthPad:
    """The truth bank's pad velocity through the applications, on the oversampled grid.

    Parameters
    ----------
    bank : Bank or ModelParams
        The truth.
    config : NodeConfig
        The truth's settings: ``force_per_pascal``, ``steps_per_period``.
    table : TemperatureTable
        The truth's ``mu_s(T)``.
    timed : sequence of TimedApplication
        The applications and where they play [s] (:func:`~brake_squeal.sim.profiles.schedule_profile`).
    settings : RigSettings

    Attributes
    ----------
    k : int
        Oversampling factor; the step is ``dt = 1 / (k * audio_rate_hz)`` [s].
    peak_y_dot : ndarray, shape (n_applications,)
        Peak |Y'| of each application so far [m/s].
    divergences : int
        Mode states that blew up and restarted from rest (as in the engine).
    """

    def __init__(self, bank, config, table, timed, settings):
        self.bank, self.config, self.table = Bank.of(bank), config, table
        fs = settings.audio_rate_hz
        self.fs, self.rate = fs, settings.input_rate_hz
        self.k = oversampling(self.bank, config.steps_per_period, fs)
        self.dt = 1.0 / (self.k * fs)
        self._apps = [(round(t.start_s * fs), round(t.end_s * fs), t) for t in timed]
        self._fade_n = round(settings.fade_s * fs)
        self._i = 0
        self._integ = None
        self._integs = {}
        self._out = np.empty((min(_MAX_CALL_STEPS, CHUNKS_PER_BLOCK * settings.chunk_samples * self.k),
                              self.bank.n_modes, 4))
        self._out_mu = np.empty(self._out.shape[:2])
        self.peak_y_dot = np.zeros(len(self._apps))
        self.divergences = 0

    def _start(self, app):
        """A fresh integration from rest at the application's temperature (integrators are
        kept per bank: their set-up computes each mode's Hopf point)."""
        bank = self.table.bank_at(self.bank, app.temperature)
        integ = self._integs.get(bank)
        if integ is None:
            integ = self._integs[bank] = BankIntegrator(bank, self.config.steps_per_period, dt=self.dt)
        integ.state = np.zeros((bank.n_modes, 4))
        self._integ = integ

    def fill(self, a0, u):
        """Write the pad velocity of audio samples ``[a0, a0 + len(u) / k)`` into ``u``.

        Parameters
        ----------
        a0 : int
            First audio sample; blocks come in order, each right after the last.
        u : ndarray, shape (n * k,)
            Zeros on entry; sample ``i`` is Y' [m/s] at ``(a0 k + i + 1) dt``.

        Returns
        -------
        bool
            Whether an application was on in the block.
        """
        a1 = a0 + u.size // self.k
        on = False
        while self._i < len(self._apps):
            s, e, timed = self._apps[self._i]
            if s >= a1:
                break
            lo, hi = max(s, a0), min(e, a1)
            if lo < hi:
                if self._integ is None:
                    self._start(timed.application)
                self._run(timed, lo, hi, a0, u)
                self._fade(e, lo, hi, a0, u)
                seg = u[(lo - a0) * self.k:(hi - a0) * self.k]
                self.peak_y_dot[self._i] = max(self.peak_y_dot[self._i], float(np.abs(seg).max()))
                on = True
            if e > a1:
                break
            self._integ = None
            self._i += 1
        return on

    def _runs(self, timed, lo, hi):
        """(speed [m/s], audio samples) of equal speed over ``[lo, hi)``: the speed of the
        input sample before each sample, held (as published)."""
        app, fs, rate = timed.application, self.fs, self.rate
        k = max(0, math.floor(lo * rate / fs) - 1)
        while round((k + 1) * fs / rate) <= lo:
            k += 1
        runs, pos = [], lo
        while pos < hi:
            nxt = min(hi, round((k + 1) * fs / rate))
            v = app.speed_at(max(k / rate, timed.start_s) - timed.start_s)
            if runs and runs[-1][0] == v:
                runs[-1][1] += nxt - pos
            else:
                runs.append([v, nxt - pos])
            pos, k = nxt, k + 1
        return runs

    def _run(self, timed, lo, hi, a0, u):
        """Integrate audio samples ``[lo, hi)`` of the application into ``u``."""
        force = timed.application.pressure * self.config.force_per_pascal
        off = (lo - a0) * self.k
        for v, n in self._runs(timed, lo, hi):
            left = n * self.k
            while left:
                m = min(left, self._out.shape[0])
                try:
                    states, _mu = self._integ.advance(m, v, force, 1, self._out, self._out_mu)
                except DivergenceError as exc:
                    states = exc.result[0]
                    mode = getattr(exc, "mode", None)
                    self._integ.state[slice(None) if mode is None else mode] = 0.0
                    self.divergences += 1
                done = max(1, states.shape[0])
                u[off:off + states.shape[0]] = states[:, :, 3].sum(axis=1)
                off, left = off + done, left - done

    def _fade(self, e, lo, hi, a0, u):
        """The raised-cosine fade over the application's last ``fade_s`` (ends at sample ``e``)."""
        f0 = e - self._fade_n
        if self._fade_n <= 0 or hi <= f0:
            return
        k = self.k
        i0, i1 = max(lo, f0) * k, hi * k
        x = (np.arange(i0, i1) - f0 * k + 1) / (self._fade_n * k)
        u[i0 - a0 * k:i1 - a0 * k] *= 0.5 * (1.0 + np.cos(np.pi * x))


# ----------------------------------------------------------------------------- the microphone
class Microphone:
    """The microphone: radiated pad velocity, anti-aliased to the audio rate, plus seeded noise,
    quantised (see the module docstring).

    Parameters
    ----------
    settings : RigSettings
    k : int
        Oversampling factor of the pad velocity.

    Attributes
    ----------
    noise_rms_pa : float
        RMS of the added noise [Pa].
    clipped : int
        Samples clipped so far.
    taps : ndarray, shape (24 k + 1,)
        The anti-alias FIR at ``k * audio_rate_hz``.
    """

    def __init__(self, settings, k):
        self.settings, self.k = settings, k
        fs = settings.audio_rate_hz
        self.taps = signal.firwin(_TAPS_PER_K * k + 1, 0.5 * fs, window=("kaiser", _KAISER_BETA),
                                  fs=k * fs) if k > 1 else np.ones(1)
        # history: ext = hist + u, output m of a block at ext index len(hist) + m k + k - 1,
        # a multiple of k when len(hist) = q k + 1 >= taps - 1
        self._q = max(0, math.ceil((self.taps.size - 2) / k))
        self._hist = np.zeros(self._q * k + 1)
        self._live = False
        self._rng = np.random.default_rng(settings.seed)
        self.noise_rms_pa = noise_rms_pa(settings.noise_dba, fs)
        self.clipped = 0

    def block(self, u, on):
        """PCM of one block.

        Parameters
        ----------
        u : ndarray, shape (n * k,)
            Pad velocity [m/s] on the oversampled grid (:meth:`TruthPad.fill`).
        on : bool
            False: ``u`` is all zero (skips the filter once its history is zero too).

        Returns
        -------
        bytes
            ``n`` S16LE samples.
        """
        n = u.size // self.k
        if on or self._live:
            ext = np.concatenate((self._hist, u))
            pa = signal.upfirdn(self.taps, ext, 1, self.k)[self._q + 1:self._q + 1 + n]
            pa *= self.settings.radiation_pa_per_mps
            self._hist = ext[ext.size - self._hist.size:]
            self._live = on
        else:
            pa = np.zeros(n)
        pa += self._rng.standard_normal(n) * self.noise_rms_pa
        data, clipped = encode(pa / self.settings.mic_pa_per_full_scale, SAMPLE_FORMAT)
        self.clipped += clipped
        return data


# ----------------------------------------------------------------------------- the rig
class VirtualRig:
    """A rig whose brake is ``truth``, played through ``schedule`` (see the module docstring).

    Parameters
    ----------
    truth : Bank or ModelParams
    schedule : Schedule
    settings : RigSettings, optional
    config : NodeConfig, optional
        The truth's settings (``force_per_pascal``, ``pad_radius``, ``steps_per_period``;
        default the node's defaults).
    table : TemperatureTable, optional
        The truth's ``mu_s(T)`` (default flat).
    start_ns : int
        Stamp of rig time 0 [ns].

    Attributes
    ----------
    profile : Profile
        The schedule as played (applications and gaps).
    duration_s : float
        Rig time of the schedule, its last gap included [s].
    end_ns : int
        The last stamp.
    counts : dict of str to int
        Messages produced per topic key.
    """

    def __init__(self, truth, schedule, settings=None, config=None, table=None, start_ns=0):
        self.settings = RigSettings() if settings is None else settings
        self.config = NodeConfig() if config is None else config
        self.table = TemperatureTable() if table is None else table
        self.truth = Bank.of(truth)
        self.schedule = schedule
        self.start_ns = int(start_ns)
        s = self.settings
        self.profile = schedule_profile(schedule, s.gap_s)
        self.duration_s = self.profile.duration
        self.pad = TruthPad(self.truth, self.config, self.table, self.profile.applications, s)
        self.mic = Microphone(s, self.pad.k)
        self._starts = [t.start_s for t in self.profile.applications]
        self.n_chunks = math.ceil(round(self.duration_s * s.audio_rate_hz) / s.chunk_samples)
        self.n_inputs = math.floor(self.duration_s * s.input_rate_hz + 1e-9) + 1
        self.end_ns = max(self._stamp_ns(self.n_chunks * s.chunk_samples, s.audio_rate_hz),
                          self._stamp_ns(self.n_inputs - 1, s.input_rate_hz))
        self.counts = dict.fromkeys(RIG_TOPICS, 0)
        self._merged = heapq.merge(self._info(), self._temperatures(), self._inputs(),
                                   self._microphone(), key=lambda m: (m[0], _ORDER[m[1]]))
        self._pending = None

    def _stamp_ns(self, k, rate_hz):
        """Stamp of sample ``k`` of a stream at ``rate_hz`` [ns] (exact for whole rates)."""
        if float(rate_hz).is_integer():
            r = int(rate_hz)
            return self.start_ns + (2 * k * _NS + r) // (2 * r)
        return self.start_ns + round(k * (_NS / rate_hz))

    @property
    def done(self):
        """bool: every message has been produced."""
        return self._pending is None and self._merged is None

    @property
    def next_ns(self):
        """int or None: the stamp of the next message [ns] (None when done)."""
        if self._pending is None and self._merged is not None:
            self._pending = next(self._merged, None)
            if self._pending is None:
                self._merged = None
        return None if self._pending is None else self._pending[0]

    def step(self, t_end_ns):
        """The rig's messages with stamps up to ``t_end_ns`` not produced before.

        Parameters
        ----------
        t_end_ns : int
            [ns], on the rig's clock (``start_ns`` is rig time 0).

        Returns
        -------
        list of (str, int, bytes)
            ``(topic key, stamp [ns], serialized CDR)`` in stamp order.
        """
        out = []
        while True:
            nxt = self.next_ns
            if nxt is None or nxt > t_end_ns:
                break
            stamp, key, data = self._pending
            self._pending = None
            self.counts[key] += 1
            out.append((key, stamp, data))
        return out

    def info_message(self):
        """The serialized AudioInfo of the microphone."""
        fs = self.settings.audio_rate_hz
        return pack_audio_info(1, fs, SAMPLE_FORMAT, 16 * fs, CODING_FORMAT)

    def temperature_at(self, t):
        """The brake temperature at rig time ``t`` [s] [degC] (NaN: none given)."""
        timed = self.profile.applications
        i = max(0, int(np.searchsorted(self._starts, t, side="right")) - 1)
        cur = timed[i]
        t0 = cur.application.temperature
        if t < cur.end_s or i + 1 == len(timed):
            return t0
        nxt = timed[i + 1]
        t1 = nxt.application.temperature
        if math.isnan(t0) or math.isnan(t1):
            return t1 if math.isnan(t0) else t0
        return t0 + (t1 - t0) * (t - cur.end_s) / (nxt.start_s - cur.end_s)

    # ------------------------------------------------------------ the streams
    def _info(self):
        data = self.info_message()
        for j in range(math.floor(self.duration_s / self.settings.info_period_s + 1e-9) + 1):
            yield self.start_ns + round(j * self.settings.info_period_s * _NS), "audio_info", data

    def _temperatures(self):
        rate = self.settings.temperature_rate_hz
        for j in range(math.floor(self.duration_s * rate + 1e-9) + 1):
            temp = self.temperature_at(j / rate)
            if not math.isnan(temp):
                ns = self._stamp_ns(j, rate)
                yield ns, "temperature", pack_temperature(*divmod(ns, _NS), temp)

    def _inputs(self):
        s = self.settings
        rate, pad = s.input_rate_hz, self.config.pad_radius
        block = 1000
        for k0 in range(0, self.n_inputs, block):
            ks = np.arange(k0, min(self.n_inputs, k0 + block))
            speeds = self.profile.speed(ks / rate)
            pressures = self.profile.pressure(ks / rate)
            for k, v, p in zip(ks.tolist(), np.atleast_1d(speeds).tolist(),
                               np.atleast_1d(pressures).tolist()):
                ns = self._stamp_ns(k, rate)
                sec, nsec = divmod(ns, _NS)
                yield ns, "pressure", pack_fluid_pressure(sec, nsec, p)
                yield ns, "wheel", pack_joint_state(sec, nsec, s.joint, v / pad)

    def _microphone(self):
        s, k = self.settings, self.pad.k
        n, fs = s.chunk_samples, s.audio_rate_hz
        for c0 in range(0, self.n_chunks, CHUNKS_PER_BLOCK):
            m = min(CHUNKS_PER_BLOCK, self.n_chunks - c0)
            u = np.zeros(m * n * k)
            on = self.pad.fill(c0 * n, u)
            data = self.mic.block(u, on)
            for j in range(m):
                ns = self._stamp_ns((c0 + j + 1) * n, fs)
                yield ns, "microphone", pack_audio_data_stamped(
                    *divmod(ns, _NS), data[2 * n * j:2 * n * (j + 1)])
