"""Node parameters of ``brake_squeal_node`` besides the model parameters (pure, no ROS).

One table, :data:`NODE_PARAM_SPECS`, drives the ROS parameter declarations
(descriptions, units, ranges), the validation of run-time changes and the
README table. The model parameters (:data:`brake_squeal.params.PARAM_SPECS`)
are declared as node parameters too, with the same names.
"""

from dataclasses import dataclass, fields

from brake_squeal.errors import ParameterError
from brake_squeal.params import PARAM_SPECS, register_node_keys
from brake_squeal.sim.risk import THRESHOLD_SPECS, RiskThresholds
from brake_squeal.validation import check_range

__all__ = ["NODE_PARAM_SPECS", "NodeConfig", "validate_node_values", "register",
           "split_values"]


def _f(default, unit, description, low=None, high=None, low_open=False, high_open=False):
    return dict(type="double", default=float(default), unit=unit, description=description,
                low=low, high=high, low_open=low_open, high_open=high_open)


#: Node parameters: name -> dict(type, default, unit, description, low, high, low_open, high_open).
NODE_PARAM_SPECS = {
    "wheel_joint": dict(type="string", default="", unit="", description=
                        "JointState entry whose velocity is the wheel speed ('' = first entry)"),
    "pad_radius": _f(0.1, "m", "effective friction radius: sliding speed v = omega * pad_radius",
                     0.0, 10.0, low_open=True),
    "force_per_pascal": _f(1e-4, "N/Pa", "brake force per brake pressure (1e-4: 1 MPa -> 100 N)",
                           0.0, 1.0),
    "state_rate_hz": _f(1000.0, "Hz", "publication rate of /brake_squeal/vibration",
                        0.1, 10000.0),
    "risk_rate_hz": _f(50.0, "Hz", "publication rate of /brake_squeal/risk (plus on level change)",
                       0.1, 1000.0),
    "diagnostic_period": _f(1.0, "s", "period of /diagnostics", 0.01, 3600.0),
    "input_timeout": _f(0.5, "s", "an input older than this is STALE", 0.0, 3600.0,
                        low_open=True),
    "block_period": _f(0.002, "s", "simulated time integrated per real-time tick",
                       0.0005, 0.02),
    "max_lag": _f(0.1, "s", "if the simulation falls behind the clock by more than this it "
                  "skips ahead (counted overrun)", 0.001, 10.0),
    "summary_window": _f(0.01, "s", "window of the Ydot peak/RMS/frequency summary",
                         0.001, 0.1),
    "steps_per_period": _f(40.0, "-", "RK4 steps per period of the coalescence frequency",
                           10.0, 400.0),
    "input_rate_min_hz": _f(20.0, "Hz", "input rate below this is reported (WARN)", 0.0, 1e6),
    "input_rate_max_hz": _f(5000.0, "Hz", "input rate above this is reported (WARN)",
                            0.0, 1e6, low_open=True),
    "max_pressure": _f(1e8, "Pa", "pressures above this are rejected as implausible",
                       0.0, None, low_open=True),
    "max_sliding_speed": _f(100.0, "m/s", "|v| above this is rejected as implausible",
                            0.0, None, low_open=True),
    "risk_speed_step": _f(0.02, "m/s", "speed change that triggers an immediate risk "
                          "re-evaluation (between the periodic ones)", 0.0, 10.0, low_open=True),
    "risk_force_step": _f(0.01, "-", "relative force change that triggers an immediate risk "
                          "re-evaluation", 0.0, 1.0, low_open=True),
    "hardware_id": dict(type="string", default="brake_squeal_sim", unit="",
                        description="hardware_id of the diagnostic statuses"),
    "record_path": dict(type="string", default="", unit="", description=
                        "record the run (inputs, outputs, parameters) to this MCAP file, or a "
                        "rosbag2 bag directory if it does not end in .mcap ('' = off; set at start)"),
    "record_compression": dict(type="string", default="zstd", unit="", choices=("zstd", "lz4", "none"),
                               description="chunk compression of the recording"),
    "record_flush_period": _f(1.0, "s", "longest time between chunk flushes of the recording "
                              "(bounds the loss on a crash)", 0.05, 60.0),
}
for _name, (_default, _unit, _desc) in THRESHOLD_SPECS.items():
    NODE_PARAM_SPECS[_name] = _f(_default, _unit, _desc, 0.0, None, low_open=True)

if set(NODE_PARAM_SPECS) & set(PARAM_SPECS):  # pragma: no cover - table consistency
    raise RuntimeError("node and model parameter names overlap")


@dataclass(frozen=True)
class NodeConfig:
    """Validated node parameters (SI units); see :data:`NODE_PARAM_SPECS`."""

    wheel_joint: str = ""
    pad_radius: float = 0.1
    force_per_pascal: float = 1e-4
    state_rate_hz: float = 1000.0
    risk_rate_hz: float = 50.0
    diagnostic_period: float = 1.0
    input_timeout: float = 0.5
    block_period: float = 0.002
    max_lag: float = 0.1
    summary_window: float = 0.01
    steps_per_period: float = 40.0
    input_rate_min_hz: float = 20.0
    input_rate_max_hz: float = 5000.0
    max_pressure: float = 1e8
    max_sliding_speed: float = 100.0
    risk_speed_step: float = 0.02
    risk_force_step: float = 0.01
    hardware_id: str = "brake_squeal_sim"
    record_path: str = ""
    record_compression: str = "zstd"
    record_flush_period: float = 1.0
    squeal_on: float = THRESHOLD_SPECS["squeal_on"][0]
    squeal_off: float = THRESHOLD_SPECS["squeal_off"][0]
    warn_on: float = THRESHOLD_SPECS["warn_on"][0]
    warn_off: float = THRESHOLD_SPECS["warn_off"][0]

    def __post_init__(self):
        for f in fields(self):
            spec = NODE_PARAM_SPECS[f.name]
            value = getattr(self, f.name)
            if spec["type"] == "string":
                if not isinstance(value, str):
                    raise ParameterError(f"{f.name} must be a string, got {value!r}")
                if "choices" in spec and value not in spec["choices"]:
                    raise ParameterError(f"{f.name} must be one of {', '.join(spec['choices'])}, "
                                         f"got {value!r}")
                continue
            value = check_range(f.name, value, spec["low"], spec["high"],
                                low_open=spec["low_open"], high_open=spec["high_open"])
            object.__setattr__(self, f.name, value)
        if self.input_rate_min_hz >= self.input_rate_max_hz:
            raise ParameterError(f"input_rate_min_hz must be < input_rate_max_hz, got "
                                 f"{self.input_rate_min_hz:g} >= {self.input_rate_max_hz:g}")
        if self.max_lag < 2 * self.block_period:
            raise ParameterError(f"max_lag must be >= 2 * block_period, got {self.max_lag:g} s "
                                 f"< 2 * {self.block_period:g} s")
        self.thresholds  # validates the ordering

    @property
    def thresholds(self):
        """RiskThresholds: the squeal/warn thresholds (validated)."""
        return RiskThresholds(self.squeal_on, self.squeal_off, self.warn_on, self.warn_off)

    def replace(self, **changes):
        """Validated copy with ``changes``."""
        unknown = sorted(set(changes) - set(NODE_PARAM_SPECS))
        if unknown:
            raise ParameterError(f"unknown node parameter(s): {', '.join(unknown)}")
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return NodeConfig(**values)

    def to_dict(self):
        """``{name: value}``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def split_values(values):
    """Split a parameter mapping into (model values, node values, other names).

    Parameters
    ----------
    values : mapping of str to object

    Returns
    -------
    (dict, dict, list of str)
    """
    model, node, other = {}, {}, []
    for k, v in values.items():
        if k in PARAM_SPECS:
            model[k] = v
        elif k in NODE_PARAM_SPECS:
            node[k] = v
        else:
            other.append(k)
    return model, node, other


def validate_node_values(values, base=None):
    """NodeConfig from ``values`` on top of ``base`` (raises ParameterError)."""
    base = NodeConfig() if base is None else base
    return base.replace(**dict(values))


def register():
    """Allow the node parameter names in files read by :func:`brake_squeal.params.load_params`."""
    register_node_keys(NODE_PARAM_SPECS)


register()
