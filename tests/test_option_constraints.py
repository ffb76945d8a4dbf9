"""Option constraints: declared per options class, checked once before any work, the same on the CLI.

Every constraint of every options class is fed its boundary values, just inside and just outside,
through ``fill()`` and through ``python -m core fill``: inside values reach the method, outside
values give one ValueError (one error line on the command line) naming the option, before any work
(the method, stubbed, is never called; ``find_gaps`` never runs; the CLI never reaches ``fill_file``).
"""
from __future__ import annotations

import math
import sys
from dataclasses import fields, replace
from numbers import Integral
from pathlib import Path

import numpy as np
import pytest

from core import methods  # noqa: F401  (registers every method)
from core.__main__ import main
from core.constraints import Interval, Labels, StrOptions, constraints_of, undeclared
from core.fill import METHODS, EventFill, FillSettings, fill
from core.take import Take

core_fill = sys.modules["core.fill"]  # ``core.fill`` the attribute is the function
SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "cmu_dribble_shoot_basketball.c3d"
OPTION_CLASSES = sorted(name for name, m in METHODS.items() if m.options is not None and not name.startswith("_"))


def _take() -> Take:
    t = np.arange(40, dtype=float)[:, None, None]
    positions = np.random.default_rng(0).normal(size=(1, 4, 3)) * 100 + t
    positions[10:15, 0] = np.nan
    return Take([f"M{i}" for i in range(4)], positions, 10.0)


def _float_side(bound: float, closed: bool, towards: float) -> tuple[float, float]:
    """(just inside, just outside) a float bound; ``towards`` is a point inside."""
    step = math.nextafter(bound, towards)
    away = math.nextafter(bound, -towards if towards != 0 else -1.0) if bound != 0 else -step
    return (bound, away) if closed else (step, bound)


def boundary_values(constraint) -> tuple[list, list]:
    """(values just inside, values just outside) ``constraint``."""
    if constraint is None:
        return [None], []
    if constraint is bool:
        return [True, False], [1, "yes"]
    if isinstance(constraint, StrOptions):
        return sorted(constraint.options), ["no-such-choice", 1]
    if isinstance(constraint, Labels):
        return [("M1", "M2")], ["M1"]
    assert isinstance(constraint, Interval)
    inside, outside = [], [float("nan")]
    for bound, closed, sign in ((constraint.left, constraint.closed in ("left", "both"), 1),
                                (constraint.right, constraint.closed in ("right", "both"), -1)):
        if bound is None:
            outside.append(sign * -math.inf)
            continue
        if constraint.type is Integral:
            first = bound if closed else bound + sign
            inside.append(int(first))
            outside.append(int(first - sign))
        else:
            towards = bound + sign
            pair = _float_side(float(bound), closed, towards)
            inside.append(pair[0])
            outside.append(pair[1])
    if constraint.type is Integral:
        outside.append(float(inside[0]))  # a float where a whole number is wanted
    return inside, outside


def cases(options_class: type) -> list[tuple[str, object, bool]]:
    """(option, value, allowed) for every boundary value of every declared constraint."""
    out = []
    for name, allowed in constraints_of(options_class).items():
        for constraint in allowed:
            inside, outside = boundary_values(constraint)
            out += [(name, v, True) for v in inside]
            out += [(name, v, False) for v in outside if not any(_ok(v, c) for c in allowed)]
    return out


def _ok(value, constraint) -> bool:
    from core.constraints import _satisfies

    return _satisfies(value, constraint)


@pytest.fixture
def stubbed(monkeypatch):
    """The named method with its function replaced by one that records each call (and no prepare
    step), and ``find_gaps`` recording each call: what ``fill`` does first."""
    calls = {"method": [], "find_gaps": 0}

    def stub(take, event, prior, options=None):
        calls["method"].append(options)
        return EventFill(np.full((event.stop - event.start, len(event.markers), 3), np.nan))

    real_find_gaps = core_fill.find_gaps

    def find_gaps(*args, **kwargs):
        calls["find_gaps"] += 1
        return real_find_gaps(*args, **kwargs)

    monkeypatch.setattr(core_fill, "find_gaps", find_gaps)

    def install(name: str):
        monkeypatch.setitem(METHODS, name, replace(METHODS[name], function=stub, prepare=None))
        return calls

    return install


def test_every_option_of_every_class_declares_its_constraints():
    classes = [METHODS[name].options for name in OPTION_CLASSES] + [FillSettings]
    assert {cls.__name__: undeclared(cls) for cls in classes} == {cls.__name__: [] for cls in classes}
    for cls in classes:
        assert set(constraints_of(cls)) <= {f.name for f in fields(cls)}, cls


@pytest.mark.parametrize("method", OPTION_CLASSES)
def test_boundary_values_through_fill(method, stubbed):
    cls = METHODS[method].options
    for name, value, allowed in cases(cls):
        calls = stubbed(method)
        before = (len(calls["method"]), calls["find_gaps"])
        if allowed:
            fill(_take(), method=method, settings=FillSettings(workers=1), **{name: value})
            assert getattr(calls["method"][-1], name) == value, (name, value)
            continue
        with pytest.raises(ValueError) as raised:
            fill(_take(), method=method, **{name: value})
        message = str(raised.value)
        assert f"{method!r} option {name!r}" in message and repr(value) in message, message
        assert "\n" not in message
        assert (len(calls["method"]), calls["find_gaps"]) == before, (name, value)  # no work done


@pytest.mark.parametrize("method", [m for m in OPTION_CLASSES if not METHODS[m].delegates])
def test_auto_checks_the_options_it_passes_on(method, stubbed):
    """``auto`` hands every method its own options: their constraints hold through auto too."""
    calls = stubbed("auto")
    for name, value, allowed in cases(METHODS[method].options):
        owners = [m.options for m in METHODS.values() if not m.delegates and name in m.own_options()]
        if allowed or any(_ok(value, c) for cls in owners for c in constraints_of(cls)[name]):
            continue  # another method's declaration accepts it (rigid's and pattern's donors)
        owner_names = "|".join(m.name for m in METHODS.values() if not m.delegates and name in m.own_options())
        with pytest.raises(ValueError, match=f"'({owner_names})' option {name!r} must be"):
            fill(_take(), method="auto", **{name: value})
    assert calls == {"method": [], "find_gaps": 0}


def _text(value) -> str:
    if isinstance(value, tuple):
        return ",".join(value)
    return "none" if value is None else str(value).lower() if isinstance(value, bool) else repr(value) \
        if isinstance(value, float) else str(value)


@pytest.fixture
def cli_spy(monkeypatch):
    """``fill_file`` (where the command line starts reading) replaced by a recorder."""
    import core.cli.fill as cli_fill

    seen = []

    def spy(source, output, **kwargs):
        seen.append(kwargs)
        return {"notes": [], "summary": {"gaps": 0, "filled_gaps": 0, "filled_samples": 0, "low_confidence_gaps": 0}}

    monkeypatch.setattr(cli_fill, "fill_file", spy)
    return seen


@pytest.mark.parametrize("method", OPTION_CLASSES)
def test_boundary_values_through_the_command_line(method, cli_spy, tmp_path, capsys):
    for name, value, allowed in cases(METHODS[method].options):
        labels = any(isinstance(c, Labels) for c in constraints_of(METHODS[method].options)[name])
        if labels and not allowed:
            continue  # any text is a list of names: a lone string is only possible from Python
        if isinstance(value, tuple) and method == "auto":
            value = ("linear", "spline")  # auto's candidates
        before = len(cli_spy)
        code = main(["fill", str(SAMPLE), "-o", str(tmp_path / "out.c3d"), "--method", method,
                     "--option", f"{name}={_text(value)}"])
        err = capsys.readouterr().err.strip().splitlines()
        if allowed:
            assert code == 0, (name, value, err)
            assert cli_spy[-1]["options"][name] == value
            continue
        assert code == 2 and len(err) == 1 and f"option {name!r}" in err[0], (name, value, err)
        assert len(cli_spy) == before  # refused before any work


SETTING_FLAGS = {"max_gap": "--max-gap", "min_confidence": "--min-confidence", "workers": "--workers",
                 "time_limit": "--time-limit"}


def test_fill_settings_boundary_values(cli_spy, tmp_path, capsys):
    for name, value, allowed in cases(FillSettings):
        if allowed:
            assert getattr(FillSettings(**{name: value}), name) == value
        else:
            with pytest.raises(ValueError, match=f"'{name}'"):
                FillSettings(**{name: value})
        flag = SETTING_FLAGS.get(name)
        if flag is None or value is None or isinstance(value, (str, bool)) \
                or (name == "workers" and isinstance(value, float)):
            continue  # context is not a flag; a flag left out is None; argparse reads --workers as int
        before = len(cli_spy)
        code = main(["fill", str(SAMPLE), "-o", str(tmp_path / "out.c3d"), "--method", "linear",
                     f"{flag}={value!r}"])
        err = capsys.readouterr().err.strip().splitlines()
        if allowed:
            assert code == 0 and getattr(cli_spy[-1]["settings"], name) == value, (flag, value, err)
        else:
            assert code == 2 and len(err) == 1 and err[0].startswith(f"error: {flag} must be"), (flag, value, err)
            assert len(cli_spy) == before


def test_solver_choices_come_from_the_declaration(cli_spy, tmp_path, capsys):
    from core.constraints import choices
    from core.methods.datadriven import DataDrivenOptions

    assert choices(DataDrivenOptions, "solver") == ("banded", "gradient")
    out = str(tmp_path / "out.c3d")
    for solver in choices(DataDrivenOptions, "solver"):
        assert main(["fill", str(SAMPLE), "-o", out, "--method", "datadriven", "--solver", solver]) == 0
        assert cli_spy[-1]["options"]["solver"] == solver
    assert main(["fill", str(SAMPLE), "-o", out, "--method", "datadriven", "--solver", "newton"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "error: --solver must be one of 'banded', 'gradient'; got 'newton'"


def test_unknown_and_malformed_command_line_options(cli_spy, tmp_path, capsys):
    out = str(tmp_path / "out.c3d")
    assert main(["fill", str(SAMPLE), "-o", out, "--method", "spline", "--option", "k=3"]) == 2
    assert "unknown option(s) 'k' for fill method 'spline'" in capsys.readouterr().err
    assert main(["fill", str(SAMPLE), "-o", out, "--method", "spline", "--option", "window"]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err
    assert main(["fill", str(SAMPLE), "-o", out, "--method", "auto", "--option", "k=4"]) == 0
    assert cli_spy[-1]["options"]["k"] == 4 and not capsys.readouterr().err.count("error")
    for donors in (1, 3):  # pattern's and rigid's, both through auto
        assert main(["fill", str(SAMPLE), "-o", out, "--method", "auto", "--option", f"donors={donors}"]) == 0
        assert cli_spy[-1]["options"]["donors"] == donors
    assert main(["fill", str(SAMPLE), "-o", out, "--method", "auto", "--option", "donors=0"]) == 2
    assert "option 'donors' must be an int" in capsys.readouterr().err


def test_the_reported_cases_fail_before_any_work(stubbed):
    """From the Python API these failed mid-work or were silently changed."""
    for method, option, value in (("datadriven", "k", 0), ("spline", "window", -5), ("pca", "min_cum_sv", 7.0),
                                  ("auto", "trials", 0), ("rigid", "donors", -2)):
        calls = stubbed(method)
        with pytest.raises(ValueError, match=f"option {option!r} must be an? (int|float) in the range"):
            fill(_take(), method=method, **{option: value})
        assert calls == {"method": [], "find_gaps": 0}


def test_numpy_scalars_are_numbers_and_booleans_are_not(stubbed):
    calls = stubbed("pca")
    fill(_take(), method="pca", min_cum_sv=np.float64(0.9), join=np.True_, settings=FillSettings(workers=np.int64(1)))
    assert calls["method"][-1].min_cum_sv == 0.9 and calls["method"][-1].join
    with pytest.raises(ValueError, match="'join' must be True or False; got 1"):
        fill(_take(), method="pca", join=1)
    calls = stubbed("spline")
    before = len(calls["method"])
    with pytest.raises(ValueError, match="'window' must be an int"):
        fill(_take(), method="spline", window=True)
    assert len(calls["method"]) == before


def test_an_option_two_methods_declare_passes_through_auto_if_one_accepts_it(stubbed):
    """``donors``: rigid's at least 3, pattern's 1 or 2. Through auto any of those is accepted, and
    each method run with a value it does not accept refuses it."""
    calls = stubbed("auto")
    for donors in (1, 2, 3, 4):
        fill(_take(), method="auto", donors=donors, settings=FillSettings(workers=1))
        assert calls["method"][-1].passed == {"donors": donors}
    with pytest.raises(ValueError, match="'rigid' option 'donors' must be an int in the range \\[3, inf\\)"):
        fill(_take(), method="auto", donors=0)
    with pytest.raises(ValueError, match="'pattern' option 'donors'"):
        METHODS["pattern"].parse({"donors": 3})
