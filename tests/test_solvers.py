"""Banded exact solve vs the paper's multi-resolution scheduled gradient descent."""
import sys
from pathlib import Path

import numpy as np
import pytest

from core.energy import energy
from core.gaps import find_gaps, group_events
from core.solvers import solve_banded, solve_gradient
from tests.test_energy import make_problem


def test_banded_solution_is_the_minimum():
    p = make_problem(pose_weight=True)
    x = solve_banded(p)
    value, grad = energy(x, p)
    assert np.abs(grad).max() < 1e-8 * max(1.0, value)
    assert np.array_equal(x[~p.unknown], p.known[~p.unknown])  # observed samples untouched
    rng = np.random.default_rng(0)
    for _ in range(5):
        worse = x + np.where(p.unknown[..., None], rng.normal(0, 1, x.shape), 0.0)
        assert energy(worse, p)[0] > value


def test_gradient_descent_reaches_the_banded_energy_synthetic():
    p = make_problem()
    exact = energy(solve_banded(p), p)[0]
    history = []
    x = solve_gradient(p, history=history)
    assert abs(energy(x, p)[0] - exact) / exact <= 1e-3
    assert history == sorted(history, reverse=True)  # monotone descent


def _real_problem(take, marker_names, start, length, **options):
    from core.methods.datadriven import DataDrivenOptions, event_problem

    positions = take.positions.copy()
    cols = take.indices(marker_names)
    positions[start:start + length, cols] = np.nan
    punched = take.with_positions(positions)
    mask = np.zeros(punched.missing.shape, bool)
    mask[start:start + length, cols] = True
    event = group_events(find_gaps(mask))[0]
    return event_problem(punched, event, None, DataDrivenOptions(**options))


@pytest.mark.parametrize("markers,length", [(("LUPA", "LELB", "LFRM", "LWRA", "LWRB", "LFIN"), 60),
                                            (("LKNE",), 90)])
def test_both_solvers_reach_the_same_energy_on_real_gaps(c3d41_dir, markers, length):
    from core.c3d_io import read_c3d

    take = read_c3d(str(c3d41_dir / "85_02.c3d"))
    setup = _real_problem(take, markers, 300, length)
    p = setup.problem
    exact = energy(solve_banded(p), p)[0]
    x = solve_gradient(p, coarse_targets=setup.coarse, levels=3)
    assert abs(energy(x, p)[0] - exact) / exact <= 1e-3
    assert np.array_equal(x[~p.unknown], p.known[~p.unknown])


def test_bone_terms_through_the_iterative_solver(c3d41_dir):
    from core.c3d_io import read_c3d

    take = read_c3d(str(c3d41_dir / "85_02.c3d"))
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from datadriven_variants import add_bones
    from core.normalise import to_z_up

    setup = _real_problem(take, ("LWRA",), 300, 60)
    query = setup.query
    add_bones(setup.problem, query.window, to_z_up(take.positions, query.up), list(query.labels),
              list(query.markers), list(query.visible), 5.0)
    p = setup.problem
    assert len(p.bones) > 0
    x0 = solve_banded(p)
    x = solve_gradient(p, x0=x0, levels=1)
    assert energy(x, p)[0] < energy(x0, p)[0]
