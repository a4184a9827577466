"""The one place that turns a `Design` into objects: plant, nominal law, controller, closed loop.

Every stage below takes objects, not a design: the simulator a plant and a controller,
the exporter a controller, the verifier a plant, a controller and a region. This module
maps the design file's names to those objects (`hgdctl.config.choices`) and caches the
compiled closed loop of each design (designs differing only in values share code).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import control

from hgdctl.config.choices import LAWS
from hgdctl.config.design import Design
from hgdctl.control.controller import Controller
from hgdctl.control.laws import Law, Smc
from hgdctl.control.nominal import NominalDesign, design_nominal
from hgdctl.model.plant import HarmonicDrive
from hgdctl.sim.closedloop import ClosedLoop
from hgdctl.sim.result import SimResult


@dataclass(frozen=True)
class Parts:
    """A design's objects."""

    plant: HarmonicDrive
    nominal: NominalDesign
    law: Law
    controller: Controller


def make_law(design: Design) -> Law:
    """Return the sliding-mode law of ``controller.kind`` with the design's gains."""
    cls = LAWS[design.controller.kind]
    spec = design.controller
    kwargs = {f.name: getattr(spec, f.name) for f in dataclasses.fields(cls) if hasattr(spec, f.name)}  # type: ignore[arg-type]
    if cls is Smc:
        kwargs["C"] = tuple(design.nominal.C)
    return cls(**kwargs)


def make_plant(design: Design) -> HarmonicDrive:
    """Return the design's plant."""
    return HarmonicDrive(design.plant)


def nominal_model(design: Design) -> control.StateSpace:
    """Return the nominal linear model (A, B) of the design's plant, with output e (rad), as a `control.StateSpace`."""
    return make_plant(design).nominal_ss()


def build(design: Design, ts: float | None = None) -> Parts:
    """Return the design's plant, nominal design, law and controller (period ``ts``, default the design's)."""
    plant = make_plant(design)
    nominal = design_nominal(design.nominal, plant.nominal_ss(), design.source)
    law = make_law(design)
    period = design.simulation.ts if ts is None else ts
    controller = Controller(
        law,
        nominal,
        plant.A,
        plant.B,
        ts=period,
        source=design.source,
        amplifier=plant.amplifier,
        anti_windup=design.controller.anti_windup == "applied",
    )
    return Parts(plant, nominal, law, controller)


_CACHE: dict[str, ClosedLoop] = {}


def closed_loop(design: Design) -> ClosedLoop:
    """Return the (cached) `ClosedLoop` of a design; designs differing only in values share compiled code."""
    key = design.digest()
    if key not in _CACHE:
        parts = build(design)
        _CACHE[key] = ClosedLoop(parts.plant, parts.controller, design.simulation, design.name, design.source)
    return _CACHE[key]


def simulate(design: Design, dt: float | None = None) -> SimResult:
    """Simulate a design's closed loop (plant + controller) and return the logs.

    Parameters
    ----------
    design : Design
        A validated design (`hgdctl.load_design`).
    dt : float, optional
        A fixed RK4 step (s), which selects RK4; default the design's ``simulation.method``
        (``adaptive``: the design's tolerances; ``rk4``: ``simulation.dt`` or, when that is 0,
        the step chosen from the closed loop's largest Jacobian eigenvalue).

    Returns
    -------
    SimResult
    """
    return closed_loop(design).run(dt=dt)
