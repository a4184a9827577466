"""The export of a design: its controller at the export's period, its record, its closed-loop check."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from hgdctl.codegen import sil
from hgdctl.codegen.export import REALS, CompiledExport, ExportResult, export
from hgdctl.config.build import build, closed_loop
from hgdctl.config.design import Design
from hgdctl.control.surfaces import INTEGRATIONS
from hgdctl.core.errors import DesignError, HgdctlError

#: The float and s-form checks run on the smooth scenario: the nonlinear plant is chaotically sensitive (README).
SMOOTH = {"plant.friction": False, "plant.backlash": "none"}


def export_design(design: Design, ts: float | None = None, integration: str | None = None) -> Design:
    """Return the design with the export's period and integration applied and checked."""
    overrides: dict = {}
    if ts is not None:
        overrides["simulation.ts"] = float(ts)
    if integration is not None:
        if integration not in INTEGRATIONS:
            raise DesignError("--integration", "controller.integration", f"{integration!r}: use exact or euler")
        overrides["controller.integration"] = integration
    d = design.replace(overrides) if overrides else design
    if not d.simulation.ts > 0:
        raise DesignError(
            d.source,
            "simulation.ts",
            "is 0 (continuous time); the C step needs a sampling period: pass --ts SECONDS (e.g. --ts 1e-5)",
        )
    return d


def record(design: Design) -> dict:
    """What the export's JSON keeps of the design: the resolved design and its digest."""
    return {"design_sha256": design.digest(), "design": design.to_dict()}


def export_files(
    design: Design,
    out_dir: str | Path,
    real: str = "double",
    ts: float | None = None,
    integration: str | None = None,
    surface_form: str | None = None,
) -> ExportResult:
    """Write the C export of a design's controller step (`hgdctl.codegen.export.export`) and return what was written.

    ``surface_form`` ``z`` or ``s``; default ``s`` for QISMC with the exact prediction, else ``z``.
    """
    if real not in REALS:
        raise HgdctlError(f"--real {real!r}: use double or float")
    d = export_design(design, ts, integration)
    parts = build(d)
    return export(
        parts.controller,
        d.name,
        out_dir,
        real=real,
        record=record(d),
        x0=np.array(d.simulation.x0),
        plant_description="a harmonic gear drive",
        state_names=tuple(f"{s} ({u})" for s, u in zip(parts.plant.state_names, parts.plant.state_units, strict=True)),
        form=surface_form,
    )


def sil_check(
    design: Design,
    out_dir: str | Path | None = None,
    real: str = "double",
    ts: float | None = None,
    integration: str | None = None,
    surface_form: str | None = None,
) -> sil.SilReport:
    """Export (into ``out_dir`` or a temporary folder), compile, and check the C in the loop (`hgdctl.codegen.sil`).

    Returns a `SilReport`; ``passed`` is False when any tolerance is exceeded.
    """
    d = export_design(design, ts, integration)
    with tempfile.TemporaryDirectory() as tmp:
        exp = export_files(d, out_dir if out_dir is not None else tmp, real=real, surface_form=surface_form)
        compiled = CompiledExport(exp)
    scenario = "design"
    # The float export, and the s form (it rounds differently from the simulator's z form), are checked
    # on the smooth plant: the nonlinear loop is chaotically sensitive to rounding (README, Exporting).
    if real == "float" or exp.surface_form == "s":
        dc = d.replace(SMOOTH)
        if not np.array_equal(closed_loop(dc).controller.params.values, closed_loop(d).controller.params.values):
            raise HgdctlError(
                f"{d.source}: the smooth check scenario changes the controller; cannot check the {real} "
                f"{exp.surface_form}-form export"
            )
        d, scenario = dc, "smooth: " + ", ".join(f"{k}={v!r}" for k, v in SMOOTH.items())
    return sil.check(closed_loop(d), compiled, scenario)
