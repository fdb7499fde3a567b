"""brake_squeal: a fitted 2-DoF minimal model of disc-brake squeal, its complex
eigenvalue analysis, parameter determination, transient simulation and a ROS 2 node.

Layers (README "Layout"): this namespace is the flat numerical core, one module per
concept (``params``, ``bank``, ``model``, ``friction``, ``cea``, ``fit_targets``, ``rsm``,
``fitting``, ``fe_cea``, ``transient_kernels``, ``integrators``, ``transient``, ``run_summary``,
``stability``, ``assessment``, ``signals``, ``analysis``, ``plots``, ``schedule``,
``noise_report``, ``temperature``, ``errors``, ``validation``, ``convergence``, ``node``);
``sim/`` is the real-time engine without ROS, ``batch/`` the batch work, ``bag/`` MCAP
recordings, ``ros/`` everything that imports rclpy, ``cli/`` the command line.
Owns: the package's version and the re-exports of the core's most used names.
May import: ``cea``, ``errors``, ``fitting``, ``model``, ``params`` (the names it re-exports);
never a subpackage, ROS or MCAP.

The numerical core (this namespace) imports no ROS module; the node lives in
:mod:`brake_squeal.ros.node`. Units are SI throughout; frequencies named ``*_hz`` are
in Hz, eigenvalues in 1/s (imaginary part in rad/s).
"""

from brake_squeal.cea import (HopfMethod, HopfPoint, MuSweep, hopf_point, hopf_point_closed_form,
                  hopf_point_numerical, mu_sweep)
from brake_squeal.errors import (BrakeSquealError, ConvergenceError, DivergenceError, ParameterError,
                     ParameterFileError)
from brake_squeal.fitting import FitMethod, FitResult, FitTargets, achieved_values, fit, fit_direct, fit_rsm
from brake_squeal.model import (damping_matrix, damping_ratios, eigenvalues, force_vector, frequencies_hz,
                    mass_matrix, max_real_part, state_matrix, static_equilibrium, stiffness_matrix)
from brake_squeal.params import (FITTED_PARAMS_FILE, PAPER_PARAMS_FILE, PARAM_SPECS, ModelParams, load_params,
                     save_params)

__version__ = "0.1.0"

__all__ = [
    "__version__",
    # params
    "ModelParams", "PARAM_SPECS", "load_params", "save_params", "PAPER_PARAMS_FILE",
    "FITTED_PARAMS_FILE",
    # model
    "mass_matrix", "damping_matrix", "stiffness_matrix", "force_vector", "static_equilibrium",
    "state_matrix", "eigenvalues", "frequencies_hz", "damping_ratios", "max_real_part",
    # cea
    "MuSweep", "mu_sweep", "HopfPoint", "HopfMethod", "hopf_point", "hopf_point_closed_form",
    "hopf_point_numerical",
    # fitting
    "FitMethod", "FitTargets", "FitResult", "fit", "fit_rsm", "fit_direct", "achieved_values",
    # errors
    "BrakeSquealError", "ParameterError", "ParameterFileError", "ConvergenceError",
    "DivergenceError",
]
