"""ipywidgets front ends of the notebooks: the u0 panel and the sliding-layer panel.

Their callbacks are plain methods over `hgdctl.app.explore.Explorer`, so they are testable
without a browser (set a slider's ``value`` from code and read the results).
"""

from __future__ import annotations

import html
from typing import Any

import numpy as np

from hgdctl.app import plotting
from hgdctl.app.explore import Comparison, Exploration, Explorer, fmt_complex, lqr_variant, mu_variant, place_variant
from hgdctl.app.report import available, metrics_html, verification_html
from hgdctl.core.errors import HgdctlError


# -- widgets (notebooks) ----------------------------------------------------------------
def _widgets():
    try:
        import ipywidgets
    except ModuleNotFoundError:  # pragma: no cover - optional dependency
        raise HgdctlError("the interactive panels need ipywidgets: pip install 'hgdctl[notebooks]'") from None
    return ipywidgets


#: Pole layout of the place sliders when the base eigenvalues are not one pair and two reals (1/s).
DEFAULT_POLES = (complex(-150.0, 5000.0), -2400.0, -60.0)


def _pole_layout(eig: np.ndarray) -> tuple[complex, float, float]:
    pairs = [z for z in eig if z.imag > 0]
    reals = sorted((z.real for z in eig if z.imag == 0), reverse=True)
    if len(pairs) == 1 and len(reals) == 2:
        return pairs[0], reals[1], reals[0]
    return DEFAULT_POLES


class U0Panel:
    """Sliders for u0 (poles, LQR weights, mu rate), live e, u, pole map and metrics, and a compare button.

    Every slider change calls `update`, which evaluates the variant with the `Explorer`
    and redraws; `add_current` puts the last variant into `comparison`. ``panel.widget``
    is the box to display.
    """

    def __init__(self, explorer: Explorer) -> None:
        w = _widgets()
        self.explorer = explorer
        self.comparison = Comparison()
        self.last: Exploration | None = None
        base = explorer.base.nominal
        pair, fast, slow = _pole_layout(explorer.loop.nominal.poles)
        opts = {"continuous_update": False, "style": {"description_width": "11em"}, "layout": {"width": "32em"}}
        self.method = w.ToggleButtons(options=["mu", "place", "lqr"], value=base.method, description="u0 method")
        self.sliders = {
            "k": w.FloatLogSlider(value=base.k, base=10, min=-1, max=3, description="mu rate k (1/s)", **opts),
            "pair_re": w.FloatSlider(value=pair.real, min=-3000.0, max=-1.0, description="pair Re (1/s)", **opts),
            "pair_im": w.FloatSlider(value=pair.imag, min=0.0, max=10000.0, description="pair Im (rad/s)", **opts),
            "fast": w.FloatSlider(value=fast, min=-10000.0, max=-1.0, description="real pole 1 (1/s)", **opts),
            "slow": w.FloatSlider(value=slow, min=-1000.0, max=-0.5, description="real pole 2 (1/s)", **opts),
            "R": w.FloatLogSlider(value=base.R, base=10, min=-10, max=2, description="LQR R (1/V²)", **opts),
        }
        for i, (name, q) in enumerate(
            zip(explorer.loop.plant.state_names, base.Q or (1.0,) * explorer.loop.n, strict=True)
        ):
            self.sliders[f"Q{i}"] = w.FloatLogSlider(
                value=q, base=10, min=-4, max=12, description=f"LQR Q {name}", **opts
            )
        self.button = w.Button(description="add to comparison", icon="plus")
        self.plot = w.Image(format="png")
        self.poles = w.Image(format="png")
        self.table = w.HTML()
        self.compared = w.HTML()
        self.status = w.HTML()
        self.method.observe(self._changed, names="value")
        for s in self.sliders.values():
            s.observe(self._changed, names="value")
        self.button.on_click(lambda _: self.add_current())
        self.widget = w.VBox(
            [
                self.method,
                w.HBox([w.VBox(list(self.sliders.values())), self.poles]),
                self.status,
                self.table,
                self.plot,
                self.button,
                self.compared,
            ]
        )
        self.update()

    def nominal_overrides(self) -> dict[str, Any]:
        """Return the nominal overrides that the widgets currently describe."""
        v = {k: s.value for k, s in self.sliders.items()}
        if self.method.value == "mu":
            return mu_variant(v["k"])
        if self.method.value == "place":
            pair = complex(v["pair_re"], v["pair_im"])
            return place_variant([pair, pair.conjugate(), v["fast"], v["slow"]])
        return lqr_variant([v[f"Q{i}"] for i in range(4)], v["R"])

    def _changed(self, _change: dict) -> None:
        self.update()

    def update(self) -> Exploration | None:
        """Evaluate the current variant and redraw; on a bad variant show the message, keep the last plots."""
        try:
            ex = self.explorer.evaluate(self.nominal_overrides())
        except HgdctlError as exc:
            self.status.value = f"<b style='color:#a01010'>{html.escape(str(exc))}</b>"
            return None
        self.last = ex
        self.status.value = (
            f"{html.escape(ex.label)}: {ex.result.status}, evaluated in {ex.elapsed * 1e3:.0f} ms; "
            "eigenvalues " + ", ".join(fmt_complex(z) for z in ex.eigenvalues) + " (1/s)"
        )
        self.table.value = metrics_html({ex.label: ex.metrics})
        self.plot.value = plotting.png_bytes(plotting.overlay_figure({ex.label: ex.result}, ("e", "u")))
        poles = {k: v.eigenvalues for k, v in self.comparison.items.items()} | {"current": ex.eigenvalues}
        self.poles.value = plotting.png_bytes(plotting.pole_figure(poles))
        return ex

    def add_current(self) -> str | None:
        """Add the last evaluated variant to the comparison; return its label."""
        if self.last is None:
            return None
        label = self.comparison.add(self.last)
        self.compared.value = metrics_html(self.comparison.metrics)
        return label


class LayerPanel:
    """SMC, ISMC and QISMC on the same u0: epsilon and gains on sliders, overlays, metrics, verdicts.

    The gain-condition verdicts of the QISMC row come from ``hgdctl.analysis.verify`` when it is installed.
    """

    KINDS = ("smc", "ismc", "qismc")

    def __init__(self, explorer: Explorer, verify: bool = True) -> None:
        w = _widgets()
        self.explorer = explorer
        self.verify = verify and available("hgdctl.config.verifying")
        c = explorer.base.controller
        opts = {"continuous_update": False, "style": {"description_width": "11em"}, "layout": {"width": "32em"}}
        self.sliders = {
            "epsilon": w.FloatLogSlider(value=c.epsilon, base=10, min=-3, max=2, description="ε (units of s)", **opts),
            "lambda0": w.FloatLogSlider(value=c.lambda0, base=10, min=-1, max=4, description="QISMC λ0 (1/s)", **opts),
            "eta0": w.FloatLogSlider(value=c.eta0, base=10, min=-2, max=3, description="QISMC η0", **opts),
            "eta1": w.FloatSlider(value=c.eta1, min=0.0, max=20.0, description="QISMC η1", **opts),
            "ismc_rho": w.FloatLogSlider(value=c.ismc_rho, base=10, min=-2, max=3, description="ISMC ρ (V)", **opts),
            "smc_k": w.FloatLogSlider(value=c.smc_k, base=10, min=-1, max=3, description="SMC k (1/s)", **opts),
            "smc_eta": w.FloatLogSlider(value=c.smc_eta, base=10, min=-2, max=3, description="SMC η", **opts),
        }
        self.plot = w.Image(format="png")
        self.table = w.HTML()
        self.verdicts = w.HTML()
        for s in self.sliders.values():
            s.observe(lambda _c: self.update(), names="value")
        self.widget = w.VBox([w.VBox(list(self.sliders.values())), self.table, self.plot, self.verdicts])
        self.comparison = Comparison()
        self.update()

    def gains(self) -> dict[str, float]:
        """Return the sliding-layer gains that the sliders currently describe."""
        return {k: float(s.value) for k, s in self.sliders.items()}

    def update(self) -> Comparison:
        """Evaluate the three layers with the current gains and redraw."""
        g = self.gains()
        self.comparison = Comparison(self.explorer.evaluate(controller={**g, "kind": k}, label=k) for k in self.KINDS)
        self.table.value = metrics_html(self.comparison.metrics)
        self.plot.value = plotting.png_bytes(self.comparison.figure(("e", "u", "s")))
        if self.verify:
            self.verdicts.value = verification_html(self.comparison.items["qismc"].design)
        else:
            self.verdicts.value = (
                '<p class="note">Gain verification (hgdctl.analysis.verify) is not installed in this build.</p>'
            )
        return self.comparison
