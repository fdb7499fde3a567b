"""The figures: each plot writes a PNG (parents created) from real results."""

import numpy as np
import pytest

from brake_squeal import cea, plots, transient
from brake_squeal.params import ModelParams


def _png(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    return data


def test_save_figure_creates_parents_and_closes(tmp_path):
    fig, ax = plots.plt.subplots()
    ax.plot([0, 1], [0, 1])
    out = plots.save_figure(fig, tmp_path / "a" / "b" / "line.png")
    assert out == tmp_path / "a" / "b" / "line.png"
    _png(out)
    assert not plots.plt.fignum_exists(fig.number)


def test_cea_plots(tmp_path):
    p = ModelParams()
    sweep = cea.mu_sweep(p, np.linspace(0.0, 1.0, 41))
    hopf = cea.hopf_point(p)
    _png(plots.plot_cea(sweep, hopf, tmp_path / "cea.png"))
    _png(plots.plot_cea(sweep, None, tmp_path / "cea_no_hopf.png"))
    _png(plots.plot_cea_3d(sweep, tmp_path / "cea3d.png"))


@pytest.fixture(scope="module")
def run():
    return transient.simulate(ModelParams(), 2.5, 100.0, duration=0.01, decimation=2)


def test_transient_plots(tmp_path, run):
    _png(plots.plot_transient(run, tmp_path / "tr.png", title="v = 2.5 m/s"))
    _png(plots.plot_limit_cycles({2.5: run}, tmp_path / "lc.png", tail_s=0.005))
