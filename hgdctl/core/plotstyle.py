"""The one plot style of every figure (plain data: no matplotlib import here).

`hgdctl.app.plotting` draws the run figures with it and the campaign histograms
(`hgdctl.campaigns.store`) use it too, so that every PNG reads the same in print.
"""

from __future__ import annotations

from typing import Any

#: Resolution of written PNG files (dots per inch): sharp at 8 cm column width.
DPI = 150
#: Style shared by every figure (matplotlib rcParams names).
STYLE: Any = {  # matplotlib rcParams (typed as Any: rc_context wants its literal key type)
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "lines.linewidth": 1.2,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.5,
}
#: Colour-blind-safe palette (Okabe-Ito) with matching dash patterns for grey-scale print.
COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
DASHES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1)), (0, (1, 1)))
