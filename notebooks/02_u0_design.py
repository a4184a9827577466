# %% [markdown]
# # 2. Designing the nominal law u0, interactively
#
# **What this notebook teaches:** how the choice of u0 = -K x (pole placement, LQR
# weights, or the paper's mu = C x law with rate k) moves the closed-loop eigenvalues and
# what that does to the transmission error e, the voltage u and the regulation metrics of
# the full nonlinear closed loop (QISMC around u0). Each slider change re-simulates the
# paper scenario with the compiled loop (the gain K is a runtime parameter: no
# recompilation); the button adds the current variant to a side-by-side comparison.
#
# The loop runs as firmware will run it: the controller sampled every Ts = 10 µs with a
# zero-order hold. (The paper's continuous-time QISMC needs RK4 steps of 50 ns for the
# mu law and does not resolve at all for some LQR gains: its u1 = -N(s)/b(x) becomes a
# relay when x2 crosses 0.)

# %%
from pathlib import Path

from IPython.display import HTML, Image, Markdown, display

from hgdctl.app import plotting
from hgdctl.app.explore import Comparison, Explorer, lqr_variant, mu_variant, notebook_design, place_variant
from hgdctl.app.widgets import U0Panel

ROOT = next(p for p in [Path.cwd(), *Path.cwd().parents] if (p / "designs").is_dir())
design = notebook_design(ROOT / "designs" / "paper-qismc.toml", ["simulation.ts=1e-5"])
explorer = Explorer(design)

# %% [markdown]
# ## The panel
# Choose the method, move its sliders (the other method's sliders are ignored), press
# *add to comparison* to keep a variant.

# %%
panel = U0Panel(explorer)
display(panel.widget)

# %% [markdown]
# ## The same, from code
# The panel's callbacks are plain methods; here four variants are evaluated directly and
# compared. The mu law always has the eigenvalue -k (C is a left eigenvector of A - B K). The
# H-infinity u0 (`method = "hinf"`) attenuates a disturbance entering along the design's
# Delta A, Delta B directions; gamma = 0 designs at 1.01 gamma_opt.

# %%
comparison = Comparison()
for label, variant in [
    ("mu, k = 5 (paper)", mu_variant(5.0)),
    ("place", place_variant([-300 + 5000j, -300 - 5000j, -2400, -60])),
    ("lqr", lqr_variant([1.0, 1.0, 1e6, 1.0], 1e-6)),
    ("hinf", {**lqr_variant([1.0, 1.0, 1e6, 1.0], 1e-6), "method": "hinf", "gamma": 0.0}),
]:
    ex = explorer.evaluate(variant, label=label)
    comparison.add(ex)
    eig = ", ".join(f"{z:.4g}" for z in ex.eigenvalues)
    gamma = f"; gamma = {ex.nominal.gamma:.4g} (gamma_opt {ex.nominal.gamma_opt:.4g})" if ex.nominal.gamma else ""
    display(Markdown(f"**{label}**: eigenvalues {eig} (1/s){gamma}; evaluated in {ex.elapsed * 1e3:.0f} ms"))
display(Markdown(comparison.table()))
display(Image(plotting.png_bytes(comparison.figure(("e", "u")))))
display(Image(plotting.png_bytes(comparison.pole_figure())))

# %% [markdown]
# Setting a slider from code runs the same callback as dragging it:

# %%
panel.method.value = "mu"
panel.sliders["k"].value = 20.0
panel.add_current()
display(HTML(panel.compared.value))
