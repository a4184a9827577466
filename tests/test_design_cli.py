"""Design files and the command line: round trip, overrides, and every bad-input path."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hgdctl.app.cli import main
from hgdctl.app.reproduce import paper_design
from hgdctl.config.design import Design, load_design, to_toml
from hgdctl.sim.metrics import KEYS

DESIGNS = Path(__file__).resolve().parent.parent / "designs"


def _run(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_toml_round_trip_and_overrides() -> None:
    d = load_design(DESIGNS / "paper-qismc.toml", ["controller.epsilon=0.5", "controller.kind=smc"])
    assert d.controller.epsilon == 0.5 and d.controller.kind == "smc"
    back = load_design_text(to_toml(d))
    assert back == d


def load_design_text(text: str) -> Design:
    import tomllib

    from hgdctl.config.design import from_dict

    return from_dict(tomllib.loads(text))


@pytest.mark.parametrize("kind", ["qismc", "ismc", "smc"])
def test_shipped_paper_designs_equal_the_built_in_ones(kind: str) -> None:
    shipped = load_design(DESIGNS / f"paper-{kind}.toml")
    built_in = paper_design(kind)
    assert shipped.to_dict() | {"description": ""} == built_in.to_dict() | {"description": ""}


def test_simulate_json_has_the_metric_keys(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "m.json"
    code, text, _ = _run(
        capsys, "simulate", str(DESIGNS / "paper-qismc.toml"), "--set", "simulation.horizon=0.01", "--json", str(out)
    )
    assert code == 0
    data = json.loads(out.read_text())
    assert set(KEYS) <= set(data) and "conventions" in data
    assert "overshoot" in text


BAD = [
    ("missing.toml", None, "no such design file"),
    ("syntax.toml", "name = 'x'\n[plant\n", "TOML syntax error"),
    ("misspelt.toml", "[controller]\nepsilom = 1.0\n", "controller.epsilom: unknown key; did you mean 'epsilon'?"),
    ("type.toml", "[controller]\nlambda0 = 'big'\n", "controller.lambda0: expected a number"),
    ("sigma.toml", "[controller]\nsigma = 0.0\n", "controller.sigma: must be > 0"),
    ("eps.toml", "[controller]\nswitching = 'tanh'\nepsilon = 0.0\n", "controller.epsilon: must be > 0"),
    ("cb.toml", "[nominal]\nC = [1.0, 0.0, 0.0, 0.0]\n", "nominal.C: C B = 0 is singular"),
    ("x0.toml", "[simulation]\nx0 = [0.0, 0.0, nan, 0.0]\n", "simulation.x0[2]: must be finite"),
    ("name.toml", "name = '3d'\n", "name: '3d' cannot prefix C symbols"),
    ("choice.toml", "[controller]\nkind = 'qsmc'\n", "did you mean 'qismc'?"),
    ("rows.toml", "[montecarlo]\nrow_scale = [0.1, 0.0, 0, 0, 0, 0, 0, 0]\n", "row 1: min 0.1 > max 0; swap them"),
]


@pytest.mark.parametrize(("fname", "text", "message"), BAD)
def test_bad_design_is_one_line_exit_2_nothing_written(
    tmp_path: Path, capsys: pytest.CaptureFixture, fname: str, text: str | None, message: str
) -> None:
    path = tmp_path / fname
    if text is not None:
        path.write_text(text)
    out = tmp_path / "out.json"
    code, _, err = _run(capsys, "simulate", str(path), "--json", str(out))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hgdctl: error: ")
    assert str(path) in lines[0] and message in lines[0]
    assert "Traceback" not in err
    assert not out.exists()


def test_bad_override_names_the_option(capsys: pytest.CaptureFixture) -> None:
    code, _, err = _run(capsys, "simulate", str(DESIGNS / "paper-qismc.toml"), "--set", "controler.sigma=2")
    assert code == 2 and "--set: controler.sigma" in err


def test_console_entry_point_exits_2_without_traceback(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "hgdctl", "simulate", str(tmp_path / "nope.toml")], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
