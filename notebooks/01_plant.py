# %% [markdown]
# # 1. The harmonic gear drive plant
#
# **What this notebook teaches:** what the controller is up against. It shows the Table 1
# parameters, the two coefficient sets of (13)-(14) (`paper`, printed in (51), and
# `physical`, computed from Table 1) and how far apart they are, the open-loop poles and
# the frequency response of the nominal model u -> e, and the three nonlinear pieces that
# the nominal model leaves out: Karnopp friction, the catalog stiffness curve and the
# backlash dead zone. Every curve is evaluated from the plant's own CasADi expressions.

# %%
import os
from pathlib import Path

import casadi as ca
import control
import numpy as np
from IPython.display import Image, Markdown, display
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hgdctl.app import plotting
from hgdctl.app.explore import notebook_design
from hgdctl.model import params as P
from hgdctl.model.plant import Plant, backlash_angle, spring_torque

ROOT = next(p for p in [Path.cwd(), *Path.cwd().parents] if (p / "designs").is_dir())
design = notebook_design(ROOT / "designs" / "paper-qismc.toml")
plant = Plant(design.plant)

# %% [markdown]
# ## Parameters and the two coefficient sets

# %%
rows = [
    f"| {k} | {getattr(P, k)} |" for k in ("R_ARMATURE", "K_M", "K_B", "J_M", "J_L", "GEAR_RATIO", "K_S", "T_BREAK")
]
display(Markdown("| Table 1 | value (SI) |\n|---|---|\n" + "\n".join(rows)))
paper, physical = P.coefficients("paper"), P.coefficients("physical")
lines = ["| coefficient | paper (51) | physical (14) | difference |", "|---|---|---|---|"]
for name in ("phi21", "phi22", "phi23", "phi2u", "phi41", "phi43"):
    a, b = getattr(paper, name), getattr(physical, name)
    lines.append(f"| {name} | {a:.6g} | {b:.6g} | {100 * (a - b) / b:+.1f} % |")
display(Markdown("\n".join(lines)))

# %% [markdown]
# ## Open-loop poles and frequency response of the nominal model u -> e

# %%
sys = plant.nominal_ss()
display(Markdown("open-loop poles (1/s): " + ", ".join(f"{p:.5g}" for p in control.poles(sys))))
omega = np.logspace(1, 5, 400)
resp = control.frequency_response(sys, omega)
mag, phase = np.abs(resp.complex).ravel(), np.unwrap(np.angle(resp.complex).ravel())
fig = Figure(figsize=(6.4, 4.0), layout="constrained")
FigureCanvasAgg(fig)
ax1, ax2 = fig.subplots(2, 1, sharex=True)
ax1.loglog(omega, mag, color=plotting.COLORS[0])
ax1.set_ylabel("|e/u| (rad/V)")
ax1.set_title("nominal model u -> e", loc="left")
ax2.semilogx(omega, np.degrees(phase), color=plotting.COLORS[1])
ax2.set_ylabel("phase (deg)")
ax2.set_xlabel("frequency (rad/s)")
for ax in (ax1, ax2):
    ax.grid(True, alpha=0.35)
display(Image(plotting.png_bytes(fig)))

# %% [markdown]
# ## Friction, stiffness and backlash, from the plant's expressions
# Karnopp friction (8)-(11) is evaluated through the plant's right-hand side: the
# load-side acceleration minus the nominal part, times J_l, at a given speed with no
# spring torque and no input.

# %%
fplant = plant.function()
p = plant.params.values
speeds = np.linspace(-2e-5, 2e-5, 401)
fric = [
    P.J_L * float((fplant([0.0, 0.0, 0.0, v], 0.0, 0.0, p) - ca.mtimes(plant.A, ca.DM([0.0, 0.0, 0.0, v])))[3])
    for v in speeds
]
th = ca.SX.sym("theta")
stiff = ca.Function("T_s", [th], [spring_torque(th, ca.DM(P.K_S), ca.DM(P.T_BREAK), "piecewise")])
thetas = np.linspace(-2e-3, 2e-3, 401)
j = design.plant.backlash_width
dz = ca.Function("dz", [th], [backlash_angle(th, 0.0, j, "deadzone")])

fig = Figure(figsize=(9.6, 2.8), layout="constrained")
FigureCanvasAgg(fig)
a, b, c = fig.subplots(1, 3)
a.plot(speeds, fric, color=plotting.COLORS[0])
a.set_xlabel("load speed dq_l (rad/s)")
a.set_ylabel("friction torque (N m)")
a.set_title("Karnopp friction (8)-(11)", loc="left")
b.plot(thetas, [float(stiff(t)) for t in thetas], color=plotting.COLORS[1])
b.plot(thetas, P.K_S[0] * thetas, color="0.5", linestyle="--", label="linear K1")
b.set_xlabel("torsion angle (rad)")
b.set_ylabel("spring torque T_s (N m)")
b.set_title("stiffness (catalog curve)", loc="left")
b.legend(frameon=False)
c.plot(thetas, [float(dz(t)) for t in thetas], color=plotting.COLORS[2])
c.set_xlabel("torsion angle (rad)")
c.set_ylabel("effective angle (rad)")
c.set_title(f"backlash dead zone, j = {j:g} rad", loc="left")
for ax in (a, b, c):
    ax.grid(True, alpha=0.35)
display(Image(plotting.png_bytes(fig)))
print(
    f"horizon used by the notebooks: {design.simulation.horizon:g} s (env {os.environ.get('HGDCTL_NOTEBOOK_HORIZON')})"
)
