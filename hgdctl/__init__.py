"""hgdctl: robust sliding-mode control of harmonic gear drives, from design to C.

The data flow is the package layout::

    design.py   TOML design file -> frozen, validated `Design`
       |
    [1] plant.py       nonlinear harmonic drive as CasADi SX; nominal (A, B) StateSpace
    [2] nominal.py     u0 = -K x by place / lqr / mu (python-control) -> `NominalDesign`
    [3] surface.py     SMC / ISMC / QISMC surfaces s, their integral state, b(x)
    [4] controller.py  u = u0 + u1 as one SX law; init(x0) -> z0, step(t, x, z) -> (u, z_next)
    [5] simulate.py    compiled fixed-step closed loop -> `SimResult`
        metrics.py     regulation metrics of Tables 2-4 -> `Metrics`
    [6] verify.py      uncertainty bounds and gain conditions (31), (33)-(36), A1-A3 -> verdicts
    [7] codegen.py     C export of the controller step, compiled and checked in the loop

    around it: explore.py (u0 variants, compare), widgets.py (notebook panels),
    report.py (HTML design review), montecarlo.py (campaigns, local or Dask) with
    mcstore.py (their database, statistics and files),
    reproduce.py (the paper's tables and figures), bench.py (speed ratios), cli.py

Typical use::

    import hgdctl
    design = hgdctl.load_design("designs/paper-qismc.toml")
    result = hgdctl.simulate(design)
    print(hgdctl.metrics(result))
"""

from .controller import Controller as Controller
from .design import Design as Design
from .design import DesignError as DesignError
from .design import load_design as load_design
from .metrics import Metrics as Metrics
from .metrics import metrics as metrics
from .nominal import NominalDesign as NominalDesign
from .nominal import design_nominal as design_nominal
from .plant import Plant as Plant
from .simulate import ClosedLoop as ClosedLoop
from .simulate import SimResult as SimResult
from .simulate import closed_loop as closed_loop
from .simulate import simulate as simulate

__version__ = "0.1.0"
