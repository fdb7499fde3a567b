"""Settings of the real-time engine and node besides the model parameters.

Owns: :class:`NodeConfig` (its fields, declared with
:func:`~brake_squeal.validation.spec_field`, are the one table of node settings:
the ROS parameter descriptors with ranges and ``read_only``, the validation of
run-time changes and the README table are generated from it), the combined
table :data:`ALL_PARAM_SPECS` (model parameters are node parameters too, same
names), reading one parameter file into both (:func:`load_node_file`), and the node's
command-line arguments (:func:`add_node_arguments`: ``--params-file``, ``--record``,
``--managed``, ``--periodic`` / ``--wake-on-input``, ``--lock-parameters``,
``--ros-args``), shared by ``brake_squeal_node`` (``ros.node``) and ``brake-squeal node``
(``cli.ros``).

May import: the core (``params``, ``bank``, ``temperature``, ``noise_report``, ``validation``,
``errors``) and
:mod:`brake_squeal.sim.risk`; no ROS, no MCAP.
"""

import argparse
import dataclasses
import functools
from dataclasses import dataclass, fields

from brake_squeal.bank import (BANK_KEYS, MODE_FIELDS, bank_from_values, flat_values, flatten,
                               is_bank_key)
from brake_squeal.errors import ParameterError
from brake_squeal.noise_report import MIN_SQUEAL_S
from brake_squeal.temperature import TEMPERATURE_KEYS, TEMPERATURE_RANGE_C, table_from_values
from brake_squeal.params import PARAM_SPECS, read_ros_parameters
from brake_squeal.sim.risk import RiskThresholds
from brake_squeal.validation import Specified, spec_field, specs_of

#: The threshold fields of :class:`RiskThresholds`, reused (same specs) as node settings.
_THRESHOLD_FIELDS = {f.name: dataclasses.field(default=f.default, metadata=f.metadata)
                     for f in fields(RiskThresholds)}

__all__ = ["NODE_PARAM_SPECS", "ALL_PARAM_SPECS", "FILE_KEYS", "NodeConfig", "split_values",
           "from_values", "load_node_file", "run_parameters", "parameters_from_record", "spec_of",
           "coerce_value", "add_node_arguments"]


@dataclass(frozen=True)
class NodeConfig(Specified):
    """Validated node settings (SI units); the fields are the table (:data:`NODE_PARAM_SPECS`).

    Raises
    ------
    ParameterError
        A value outside its range (named), or an inconsistent pair
        (``input_rate_min_hz >= input_rate_max_hz``, ``max_lag < 2 * block_period``,
        mis-ordered thresholds), or a name in ``unlocked_parameters`` that is no
        parameter of the node.
    """

    wheel_joint: str = spec_field("wheel_joint", "", "", "JointState entry whose velocity is the "
                                  "wheel speed ('' = first entry)")
    pad_radius: float = spec_field("pad_radius", 0.1, "m", "effective friction radius: sliding "
                                   "speed v = omega * pad_radius", 0.0, 10.0, low_open=True)
    force_per_pascal: float = spec_field("force_per_pascal", 1e-4, "N/Pa", "brake force per brake "
                                         "pressure (1e-4: 1 MPa -> 100 N)", 0.0, 1.0)
    state_rate_hz: float = spec_field("state_rate_hz", 1000.0, "Hz", "publication rate of "
                                      "/brake_squeal/vibration", 0.1, 10000.0)
    risk_rate_hz: float = spec_field("risk_rate_hz", 50.0, "Hz", "publication rate of "
                                     "/brake_squeal/risk (plus on level change)", 0.1, 1000.0)
    diagnostic_period: float = spec_field("diagnostic_period", 1.0, "s", "period of /diagnostics",
                                          0.01, 3600.0)
    input_timeout: float = spec_field("input_timeout", 0.5, "s", "an input older than this is "
                                      "STALE", 0.0, 3600.0, low_open=True)
    block_period: float = spec_field("block_period", 0.002, "s", "simulated time integrated per "
                                     "real-time tick", 0.0005, 0.02)
    max_lag: float = spec_field("max_lag", 0.1, "s", "if the simulation falls behind the clock by "
                                "more than this it skips ahead (counted overrun)", 0.001, 10.0)
    summary_window: float = spec_field("summary_window", 0.01, "s", "window of the Ydot "
                                       "peak/RMS/frequency summary", 0.001, 0.1)
    steps_per_period: float = spec_field("steps_per_period", 40.0, "-", "integrator steps per "
                                         "period of the coalescence frequency", 10.0, 400.0)
    integrator: str = spec_field("integrator", "rk4", "", "scheme: rk4 (the paper's classic RK4) "
                                 "or etd4 (ETD-RK4, the linear part exact: at 24 steps per "
                                 "period more accurate than rk4 at 40; one mode or a bank)", choices=("rk4", "etd4"))
    input_rate_min_hz: float = spec_field("input_rate_min_hz", 20.0, "Hz", "input rate below this "
                                          "is reported (WARN)", 0.0, 1e6)
    input_rate_max_hz: float = spec_field("input_rate_max_hz", 5000.0, "Hz", "input rate above "
                                          "this is reported (WARN)", 0.0, 1e6, low_open=True)
    max_pressure: float = spec_field("max_pressure", 1e8, "Pa", "pressures above this are "
                                     "rejected as implausible", 0.0, None, low_open=True)
    max_sliding_speed: float = spec_field("max_sliding_speed", 100.0, "m/s", "|v| above this is "
                                          "rejected as implausible", 0.0, None, low_open=True)
    risk_speed_step: float = spec_field("risk_speed_step", 0.02, "m/s", "speed change that "
                                        "triggers an immediate risk re-evaluation (between the "
                                        "periodic ones)", 0.0, 10.0, low_open=True)
    risk_force_step: float = spec_field("risk_force_step", 0.01, "-", "relative force change that "
                                        "triggers an immediate risk re-evaluation", 0.0, 1.0,
                                        low_open=True)
    hardware_id: str = spec_field("hardware_id", "brake_squeal_sim", "", "hardware_id of the "
                                  "diagnostic statuses")
    record_path: str = spec_field("record_path", "", "", "record the run (inputs, outputs, "
                                  "parameters) to this MCAP file, or a rosbag2 bag directory if it "
                                  "does not end in .mcap ('' = off; set at start)", read_only=True)
    record_compression: str = spec_field("record_compression", "zstd", "", "chunk compression of "
                                         "the recording (set at start)",
                                         choices=("zstd", "lz4", "none"), read_only=True)
    record_flush_period: float = spec_field("record_flush_period", 1.0, "s", "longest time between "
                                            "chunk flushes of the recording (bounds the loss on a "
                                            "crash; set at start)", 0.05, 60.0, read_only=True)
    lock_parameters: bool = spec_field("lock_parameters", False, "", "once the node is configured "
                                       "(at start; the managed node: at its first configure) "
                                       "refuse every parameter set with the reason 'parameters "
                                       "are locked', except unlocked_parameters (set at start)",
                                       read_only=True)
    unlocked_parameters: tuple = spec_field("unlocked_parameters", (), "", "parameters that may "
                                            "still be set while lock_parameters is true (set at "
                                            "start)", read_only=True)
    temperature_c: float = spec_field("temperature_c", 20.0, "degC", "brake temperature for the "
                                      "mu_s(T) table while no brake/temperature sample has arrived",
                                      *TEMPERATURE_RANGE_C)
    temperature_timeout: float = spec_field("temperature_timeout", 5.0, "s", "brake/temperature "
                                            "older than this is STALE (WARN; its last value is "
                                            "held)", 0.0, 3600.0, low_open=True)
    mu_s_temperature_c: tuple = spec_field("mu_s_temperature_c", (), "degC", "temperatures of the "
                                           "mu_s(T) table, strictly increasing (empty: mu_s at "
                                           "every temperature; set at start)",
                                           *TEMPERATURE_RANGE_C, read_only=True, kind="double_array")
    mu_s_table: tuple = spec_field("mu_s_table", (), "-", "mu_s at those temperatures, linear "
                                   "between them, the end values outside (set at start)", 0.0,
                                   None, read_only=True, kind="double_array")
    mic_channel: int = spec_field("mic_channel", 0, "", "channel of an interleaved multi-channel "
                                  "microphone stream that is analysed (0 = the first)", 0, 255,
                                  kind="integer")
    mic_pa_per_full_scale: float = spec_field("mic_pa_per_full_scale", 0.0, "Pa", "sound pressure "
                                              "of a full-scale sample (brake-squeal mic-calibrate "
                                              "derives it; 0 = uncalibrated: levels assume 1 Pa, "
                                              "WARN; set at start)", 0.0, 1e6, read_only=True)
    squeal_band_hz: tuple = spec_field("squeal_band_hz", (1250.0, 16000.0), "Hz", "[low, high] "
                                       "band of the J2521 squeal peak (2000-16000 without a full "
                                       "suspension corner)", 20.0, 100000.0)
    squeal_threshold_dba: float = spec_field("squeal_threshold_dba", 70.0, "dB(A)", "a measured "
                                             "frame squeals when its peak level is at or above "
                                             "this (J2521: 70)", 0.0, 200.0)
    min_squeal_s: float = spec_field("min_squeal_s", MIN_SQUEAL_S, "s", "an application squeals "
                                     "(measured, or predicted) when the flag is raised this long "
                                     "(the matrix's criterion)", 0.0, 60.0)
    match_tolerance_pct: float = spec_field("match_tolerance_pct", 3.0, "%", "a measured peak "
                                            "belongs to the bank mode whose predicted frequency is "
                                            "within this", 0.0, 50.0, low_open=True)
    record_microphone: bool = spec_field("record_microphone", True, "", "the recording holds the "
                                         "microphone topics (about 96 kB/s at 48 kHz S16 mono; set "
                                         "at start)", read_only=True)
    squeal_on: float = _THRESHOLD_FIELDS["squeal_on"]
    squeal_off: float = _THRESHOLD_FIELDS["squeal_off"]
    warn_on: float = _THRESHOLD_FIELDS["warn_on"]
    warn_off: float = _THRESHOLD_FIELDS["warn_off"]

    _KIND = "node parameter"

    def __post_init__(self):
        super().__post_init__()
        if self.input_rate_min_hz >= self.input_rate_max_hz:
            raise ParameterError(f"input_rate_min_hz must be < input_rate_max_hz, got "
                                 f"{self.input_rate_min_hz:g} >= {self.input_rate_max_hz:g}")
        if self.max_lag < 2 * self.block_period:
            raise ParameterError(f"max_lag must be >= 2 * block_period, got {self.max_lag:g} s "
                                 f"< 2 * {self.block_period:g} s")
        self.thresholds  # validates the ordering
        self.temperature_table  # validates the table
        if len(self.squeal_band_hz) != 2 or self.squeal_band_hz[0] >= self.squeal_band_hz[1]:
            raise ParameterError(f"squeal_band_hz must be [low, high] with low < high, got "
                                 f"{list(self.squeal_band_hz)}")
        unknown = [n for n in self.unlocked_parameters if spec_of(n) is None and n != "use_sim_time"]
        if unknown:
            raise ParameterError(f"unlocked_parameters: no such parameter(s): {', '.join(unknown)}")

    @functools.cached_property
    def temperature_table(self):
        """TemperatureTable: ``mu_s(T)`` of :attr:`mu_s_temperature_c` and :attr:`mu_s_table`
        (built once per settings object: the real-time thread reads it every step)."""
        return table_from_values({TEMPERATURE_KEYS[0]: self.mu_s_temperature_c,
                                  TEMPERATURE_KEYS[1]: self.mu_s_table})

    @property
    def thresholds(self):
        """RiskThresholds: the squeal/warn thresholds (validated)."""
        return RiskThresholds(self.squeal_on, self.squeal_off, self.warn_on, self.warn_off)


#: Node settings' specs (:class:`~brake_squeal.validation.ParamSpec`) by name, in field order.
NODE_PARAM_SPECS = specs_of(NodeConfig)
#: Every parameter the node declares: model parameters, then node settings.
ALL_PARAM_SPECS = {**PARAM_SPECS, **NODE_PARAM_SPECS}
#: Names a parameter file may hold besides the model parameters (``modes.<name>.<field>``
#: names of a flattened bank too, see :func:`brake_squeal.bank.is_bank_key`). The ``mu_s``
#: temperature table (:mod:`brake_squeal.temperature`) is a node setting too: the node
#: applies it at its brake temperature, the matrix at each application's.
FILE_KEYS = frozenset(NODE_PARAM_SPECS) | {"use_sim_time"} | BANK_KEYS

if set(NODE_PARAM_SPECS) & set(PARAM_SPECS):  # pragma: no cover - table consistency
    raise RuntimeError("node and model parameter names overlap")


def spec_of(name):
    """ParamSpec of a node parameter name (``modes.<name>.<field>``: the field's), or None."""
    if name.startswith("modes.") and name.count(".") == 2:
        field = name.rsplit(".", 1)[1]
        return PARAM_SPECS[field] if field in MODE_FIELDS else None
    return ALL_PARAM_SPECS.get(name)


def coerce_value(name, value):
    """A parameter value as YAML gives it, typed for its spec (an int for a double becomes a
    float); names without a spec are returned unchanged."""
    spec = spec_of(name)
    return value if spec is None else spec.coerce(value)


def split_values(values):
    """Split a parameter mapping into (model values, node values, other names).

    Parameters
    ----------
    values : mapping of str to object

    Returns
    -------
    (dict, dict, list of str)
        Model values include the bank's names (``mode_names``, ``modes``,
        ``modes.<name>.<field>``).
    """
    model, node, other = {}, {}, []
    for k, v in values.items():
        if k in PARAM_SPECS or is_bank_key(k):
            model[k] = v
        elif k in NODE_PARAM_SPECS:
            node[k] = v
        else:
            other.append(k)
    return model, node, other


def from_values(values, where=""):
    """The bank and node settings from one parameter mapping (a file, a recording).

    Parameters
    ----------
    values : mapping of str to object
        Model parameters, the bank's mode groups, node settings and the other
        :data:`FILE_KEYS`.
    where : str
        Appended to the unknown-name message (e.g. ``" in FILE"``).

    Returns
    -------
    (Bank, NodeConfig, dict)
        The validated bank (a single-mode mapping is a bank of one), settings
        (defaults for names not given), and the values (ints for doubles coerced
        to float, mode groups flattened to ``modes.<name>.<field>``).

    Raises
    ------
    ParameterError
        Unknown name (all listed) or invalid value (named).
    """
    values = flatten(values)
    model, node_vals, other = split_values(values)
    other = [k for k in other if k not in FILE_KEYS]
    if other:
        raise ParameterError(f"unknown parameter(s){where}: {', '.join(sorted(other))}")
    values = {k: coerce_value(k, v) for k, v in values.items()}
    return (bank_from_values({k: values[k] for k in model}, where),
            NodeConfig().replace(**{k: values[k] for k in node_vals}), values)


def load_node_file(path):
    """:func:`from_values` of the ``brake_squeal_node`` section of a ROS parameter YAML file.

    Raises
    ------
    ParameterFileError, ParameterError
        Unreadable file, unknown name or invalid value.
    """
    return from_values(read_ros_parameters(path), f" in {path}")


def run_parameters(bank, config):
    """The parameters of a run as a recording stores them (``brake_squeal_params``).

    Parameters
    ----------
    bank : Bank
    config : NodeConfig

    Returns
    -------
    dict of str to object
        Flat names (:func:`brake_squeal.bank.flat_values`) and the node settings;
        ``mode_names`` joined by commas (mode names hold none), a bool as ``true`` /
        ``false`` and a string array joined by commas (:meth:`ParamSpec.format
        <brake_squeal.validation.ParamSpec.format>`), so every value is a scalar that
        :func:`parameters_from_record` reads back.
    """
    values = flat_values(bank)
    if "mode_names" in values:
        values["mode_names"] = ",".join(values["mode_names"])
    return {**values, **{k: NODE_PARAM_SPECS[k].format(v) for k, v in config.to_dict().items()}}


def parameters_from_record(raw, skip=()):
    """Typed parameter values of a ``brake_squeal_params`` record (the inverse of
    :func:`run_parameters`); unknown names and ``skip`` are left out.

    Parameters
    ----------
    raw : mapping of str to str
    skip : iterable of str

    Returns
    -------
    dict

    Raises
    ------
    ParameterError
        A recorded number that is not one (named).
    """
    skip = set(skip)
    out = {}
    for k, v in raw.items():
        if k in skip:
            continue
        if k == "mode_names":
            out[k] = [n for n in str(v).split(",") if n]
            continue
        spec = spec_of(k)
        if spec is None:
            continue
        out[k] = spec.parse(v) if isinstance(v, str) else spec.coerce(v)
    return out


def add_node_arguments(parser, managed_option=True):
    """Add the node's command-line arguments to ``parser`` (one table, one help text).

    The one definition behind both ways of starting the node: the console scripts
    ``brake_squeal_node`` / ``brake_squeal_lifecycle_node`` (``ros.node``) and
    ``brake-squeal node`` (``cli.ros``). The destinations are ``params_file``, ``record``,
    ``managed``, ``wake_on_input`` (True unless ``--periodic``), ``lock_parameters`` and
    ``ros_args`` (the arguments after ``--ros-args``, or None).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser (or sub-parser) to add to.
    managed_option : bool
        Add ``--managed`` (False for ``brake_squeal_lifecycle_node``, which is managed
        already).

    Returns
    -------
    argparse.ArgumentParser
        ``parser``.
    """
    parser.add_argument("--params-file", metavar="YAML",
                        help="ROS parameter YAML, e.g. written by `brake-squeal fit --out`")
    parser.add_argument("--record", metavar="FILE|DIR",
                        help="record inputs, outputs and parameters to MCAP (a directory: "
                             "rosbag2 bag)")
    if managed_option:
        parser.add_argument("--managed", action="store_true",
                            help="a lifecycle (managed) node: starts unconfigured; configure, "
                                 "activate, deactivate, cleanup, shutdown through ~/change_state")
    tick = parser.add_mutually_exclusive_group()
    tick.add_argument("--periodic", action="store_false", dest="wake_on_input",
                      help="step only every block_period (2 ms): the risk of a new input waits "
                           "for the next step (default: wake on each input arrival and step at "
                           "once when it moves the risk)")
    tick.add_argument("--wake-on-input", action="store_true", dest="wake_on_input", default=True,
                      help="wake on each input arrival (the default)")
    parser.add_argument("--lock-parameters", action="store_true",
                        help="once the node is configured (the managed node: at configure) "
                             "refuse every parameter set with 'parameters are locked', except "
                             "the names in the parameter unlocked_parameters")
    parser.add_argument("--ros-args", nargs=argparse.REMAINDER, dest="ros_args",
                        help="ROS arguments: -r __ns:=/rig1, -p NAME:=VALUE, --params-file ...")
    return parser
