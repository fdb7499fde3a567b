import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long-running variant (scripts/test -m slow)")
    config.addinivalue_line("markers", "ros: needs rclpy and DDS (runs in separate processes)")


@pytest.fixture
def paper():
    from brake_squeal import ModelParams
    return ModelParams()


@pytest.fixture
def cli(capsys):
    """Run the brake-squeal CLI in-process; returns (exit code, stdout, stderr)."""
    from brake_squeal.cli import main

    def run(*argv):
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse
            code = exc.code
        out, err = capsys.readouterr()
        return code, out, err
    return run


def pytest_collection_modifyitems(config, items):
    """Slow variants run only when asked for: ``scripts/test -m slow``."""
    if "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow variant: run with scripts/test -m slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


# Property tests explore a fixed (derandomised) set of examples, so a CI run is
# reproducible; HYPOTHESIS_PROFILE=explore draws new examples on every run.
from hypothesis import settings as _hyp_settings  # noqa: E402

_hyp_settings.register_profile("ci", derandomize=True, database=None)
_hyp_settings.register_profile("explore", derandomize=False)
_hyp_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
