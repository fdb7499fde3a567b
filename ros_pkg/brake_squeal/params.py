"""Model parameters of the 2-DoF brake squeal model and their ROS parameter YAML form.

Owns: :class:`ModelParams` (its fields are the parameter table, specs in the one
format :class:`~brake_squeal.validation.ParamSpec`), reading and writing ROS
parameter YAML, and the package's one YAML reader :func:`yaml_load` (numbers as
users write them: ``1e6``, ``2.30e9``, ``-1.5E-3`` are floats, which PyYAML's
YAML 1.1 resolver reads as strings). The temperature table of ``mu_s``
(``mu_s_temperature_c``, ``mu_s_table``; :mod:`brake_squeal.temperature`) is
accepted and checked in a parameter file beside the model parameters.
May import: ``errors``, ``validation``, ``temperature``, PyYAML; no ROS, no MCAP, no subpackage.

The YAML layout is the one ``ros2 run ... --ros-args --params-file`` reads::

    brake_squeal_node:
      ros__parameters:
        m1: 1.2
        ...

so the same file configures the node and the command-line tools.
"""

import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import yaml

from brake_squeal.errors import ParameterError, ParameterFileError
from brake_squeal.temperature import TEMPERATURE_KEYS, table_from_values
from brake_squeal.validation import Specified, read_text_file, spec_field, specs_of

__all__ = [
    "ModelParams",
    "PARAM_SPECS",
    "NODE_NAME",
    "PAPER_PARAMS_FILE",
    "FITTED_PARAMS_FILE",
    "read_ros_parameters",
    "write_ros_parameters",
    "load_params",
    "save_params",
    "parse_assignments",
    "yaml_load",
    "TEMPERATURE_KEYS",
    "load_temperature_table",
]

#: Node name under which parameters are stored in ROS parameter YAML files.
NODE_NAME = "brake_squeal_node"


class _Loader(yaml.SafeLoader):
    """SafeLoader whose float resolver also takes exponents without a dot or sign."""


# copy the resolver table (SafeLoader's own stays untouched), then swap the float rule
_Loader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in rules if tag != "tag:yaml.org,2002:float"]
    for ch, rules in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def yaml_load(text, where="YAML"):
    """Parse YAML ``text`` safely, reading numbers as users write them.

    PyYAML implements YAML 1.1, whose float rule needs a dot and a signed
    exponent: ``1e6``, ``1.0e6`` and ``2.30e9`` come back as *strings* from
    ``yaml.safe_load``. This loader reads them as floats (as YAML 1.2 and ROS do);
    integers stay integers, everything else is ``safe_load``'s.

    Parameters
    ----------
    text : str
    where : str
        Named in the error (e.g. the file).

    Returns
    -------
    object

    Raises
    ------
    ParameterFileError
        Malformed YAML (with the line).
    """
    try:
        return yaml.load(text, Loader=_Loader)   # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise ParameterFileError(f"malformed YAML in {where}{at}") from None



def _params_dir():
    """Directory of the shipped parameter files: the source tree (editable
    install) or ``<prefix>/share/brake_squeal/params`` (ament install)."""
    here = Path(__file__).resolve().parent.parent / "params"
    if here.is_dir():
        return here
    return Path(sys.prefix) / "share" / "brake_squeal" / "params"


#: Published final parameters of the paper (Sec. 3), the default.
PAPER_PARAMS_FILE = _params_dir() / "paper.yaml"
#: Parameters from ``brake-squeal fit --method direct``.
FITTED_PARAMS_FILE = _params_dir() / "fitted.yaml"


@dataclass(frozen=True)
class ModelParams(Specified):
    """Parameters of the 2-DoF minimal model (paper Sec. 2.2 and 4), SI units.

    Attributes
    ----------
    m1 : float
        Generalised mass of the two pads (normal mode, Y) [kg].
    m2 : float
        Generalised mass of the disc (torsional mode, X) [kg].
    k1 : float
        Contact stiffness [N/m].
    k2 : float
        Disc torsional stiffness [N/m].
    theta : float
        Angle between friction surface and horizontal [rad], ``|theta| < pi/2``.
    c1, c2 : float
        Modal damping of pad and disc [N s/m]; the paper gives none, default 0.
    mu_s : float
        Static friction coefficient of the negative-slope law (Eq. 23) [-].
    mu_k : float
        Negative slope of the friction law [s/m] (mu drops by mu_k per m/s).
    F_brake : float
        Brake force on the pads [N].
    friction_law : str
        ``"paper"``: Eq. 23, ``mu = sign(v) (mu_s - mu_k |v - X'/cos(theta)|)``
        (reproduces the paper for v > 0; the friction force follows the disc's
        direction of rotation, mirrored for a backward application v < 0);
        ``"signed"``: the same magnitude times ``tanh(v_rel / v_reg)``, so the
        friction force follows the sign of the relative sliding velocity
        ``v_rel = v - X'/cos(theta)``.
    v_reg : float
        Regularisation speed of the signed law [m/s].
    v_stop : float
        Disc speeds below ``v_stop`` fade the friction coefficient linearly to 0
        [m/s]: at v = 0 the disc is stopped, the pad does not slide and the
        structure is the stable frictionless 2-DoF system.
    f_contact : float
        Brake forces below ``f_contact`` fade friction the same way [N]: a
        released brake has no contact friction.
    """

    m1: float = spec_field("m1", 1.2, "kg", "generalised pad mass (normal mode Y)", 0.0, None, low_open=True)
    m2: float = spec_field("m2", 1.0, "kg", "generalised disc mass (torsional mode X)", 0.0, None, low_open=True)
    k1: float = spec_field("k1", 2.3658e9, "N/m", "contact stiffness", 0.0, None, low_open=True)
    k2: float = spec_field("k2", 2.0858e9, "N/m", "disc torsional stiffness", 0.0, None, low_open=True)
    theta: float = spec_field("theta", 0.0018, "rad", "friction surface angle",
                         -math.pi / 2, math.pi / 2, low_open=True, high_open=True)
    c1: float = spec_field("c1", 0.0, "N s/m", "pad modal damping", 0.0, None)
    c2: float = spec_field("c2", 0.0, "N s/m", "disc modal damping", 0.0, None)
    mu_s: float = spec_field("mu_s", 0.4625, "-", "static friction coefficient (Eq. 23)", 0.0, None)
    mu_k: float = spec_field("mu_k", 0.025, "s/m", "negative friction-velocity slope (Eq. 23)", 0.0, None)
    F_brake: float = spec_field("F_brake", 100.0, "N", "brake force on the pads", 0.0, None)
    friction_law: str = spec_field(
        "friction_law", "paper", "", "friction law: 'paper' (Eq. 23 on |v_rel|, force along the disc's "
        "direction sign(v)) or 'signed' (follows the sign of v_rel, tanh-regularised)", choices=("paper", "signed"))
    v_reg: float = spec_field("v_reg", 0.01, "m/s", "regularisation speed of the signed law's tanh",
                         0.0, None, low_open=True)
    v_stop: float = spec_field("v_stop", 0.01, "m/s", "below this disc speed friction fades out linearly "
                          "(disc stopped: no sliding, no friction excitation)", 0.0, None,
                          low_open=True)
    f_contact: float = spec_field("f_contact", 1.0, "N", "below this brake force friction fades out linearly "
                             "(brake released: no contact friction)", 0.0, None, low_open=True)

    @property
    def undamped(self):
        """bool: True when c1 == c2 == 0 (closed-form CEA applies)."""
        return self.c1 == 0.0 and self.c2 == 0.0

    @classmethod
    def from_dict(cls, values, *, base=None):
        """Build parameters from a mapping; missing names keep ``base`` values.

        Parameters
        ----------
        values : mapping of str to float
            Parameter values; unknown names raise :class:`ParameterError`.
        base : ModelParams, optional
            Values for names not in ``values`` (default: the paper's parameters).

        Returns
        -------
        ModelParams
        """
        base = cls() if base is None else base
        return base.replace(**dict(values))


#: The model parameters' specs (:class:`~brake_squeal.validation.ParamSpec`) by name.
PARAM_SPECS = specs_of(ModelParams)


def read_ros_parameters(path, node_name=NODE_NAME):
    """Read the ``ros__parameters`` mapping of one node from a ROS parameter YAML file.

    Parameters
    ----------
    path : str or os.PathLike
        YAML file.
    node_name : str
        Node whose parameters are read; ``/**`` wildcard sections are merged first.

    Returns
    -------
    dict
        Parameter name to value.

    Raises
    ------
    ParameterFileError
        Missing or unreadable file, malformed YAML, or no such node section.
    """
    path = Path(path)
    doc = yaml_load(read_text_file(path, "parameter"), str(path))
    if not isinstance(doc, dict):
        raise ParameterFileError(f"{path}: expected a mapping '{node_name}: ros__parameters: ...'")
    merged = {}
    for key in ("/**", node_name, "/" + node_name):
        section = doc.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ParameterFileError(f"{path}: section '{key}' has no 'ros__parameters' mapping")
        merged.update(section["ros__parameters"])
    if not merged and not any(k in doc for k in ("/**", node_name, "/" + node_name)):
        raise ParameterFileError(f"{path}: no '{node_name}' section")
    return merged


def write_ros_parameters(path, values, node_name=NODE_NAME, header=None):
    """Write ``values`` as a ROS parameter YAML file.

    Parameters
    ----------
    path : str or os.PathLike
        Output file (parent directories are created).
    values : mapping of str to scalar
        Parameters.
    node_name : str
        Node section name.
    header : str, optional
        Comment lines written at the top.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = yaml.safe_dump({node_name: {"ros__parameters": dict(values)}}, sort_keys=False)
    lines = [f"# {line}" for line in (header or "").splitlines()]
    path.write_text("\n".join(lines + [body]) if lines else body)


def load_params(path=None, overrides=None, other_keys=("use_sim_time",)):
    """Load :class:`ModelParams` from a ROS parameter YAML file.

    The file may also hold the node's settings (one file configures both): those
    names are passed in ``other_keys`` by the caller that knows them (e.g.
    :data:`brake_squeal.sim.config.FILE_KEYS`), so a typo in a model parameter is
    still an error and nothing depends on what was imported before.

    The temperature table (:data:`TEMPERATURE_KEYS`) may be in the file too: it
    is checked (:func:`load_temperature_table` returns it) and otherwise ignored
    here, since ``ModelParams.mu_s`` stays the scalar the node uses.

    Parameters
    ----------
    path : str or os.PathLike, optional
        YAML file; default :data:`PAPER_PARAMS_FILE`.
    overrides : mapping of str to float, optional
        Values applied on top of the file (e.g. from ``--set``).
    other_keys : iterable of str
        Non-model names the file may hold (ignored here).

    Returns
    -------
    ModelParams

    Raises
    ------
    ParameterFileError, ParameterError
        Unreadable file, unknown or invalid parameter (named).
    """
    values = read_ros_parameters(PAPER_PARAMS_FILE if path is None else path)
    table_from_values(values, f" in {path}")
    allowed = set(other_keys) | set(TEMPERATURE_KEYS)
    unknown = sorted(k for k in values if k not in PARAM_SPECS and k not in allowed)
    if unknown:
        raise ParameterError(f"unknown parameter(s) in {path}: {', '.join(unknown)}")
    model_values = {k: v for k, v in values.items() if k in PARAM_SPECS}
    model_values.update(overrides or {})
    return ModelParams.from_dict(model_values)


def save_params(path, params, header=None):
    """Save :class:`ModelParams` as a ROS parameter YAML file.

    Parameters
    ----------
    path : str or os.PathLike
        Output file.
    params : ModelParams
        Parameters to write (SI units).
    header : str, optional
        Comment written at the top of the file.
    """
    write_ros_parameters(path, params.to_dict(), header=header)


def parse_assignments(items):
    """Parse ``NAME=VALUE`` strings (``--set``) into a dict of values.

    Parameters
    ----------
    items : iterable of str
        Assignments such as ``"k1=2.4e9"``.

    Returns
    -------
    dict of str to float or str

    Raises
    ------
    ParameterError
        Malformed assignment, unknown name or non-numeric value.
    """
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError(f"--set expects NAME=VALUE, got {item!r}")
        if name not in PARAM_SPECS:
            raise ParameterError(f"unknown parameter {name!r} in --set")
        out[name] = PARAM_SPECS[name].parse(value.strip())
    return out


def load_temperature_table(path=None):
    """The temperature table of ``mu_s`` in a parameter file (flat when it has none).

    Parameters
    ----------
    path : str or os.PathLike, optional
        ROS parameter YAML; default :data:`PAPER_PARAMS_FILE`.

    Returns
    -------
    brake_squeal.temperature.TemperatureTable

    Raises
    ------
    ParameterFileError, ParameterError
        Unreadable file; lengths differ, temperatures not increasing, a value
        not finite or ``mu_s < 0`` (the key named).
    """
    path = PAPER_PARAMS_FILE if path is None else path
    return table_from_values(read_ros_parameters(path), f" in {path}")
