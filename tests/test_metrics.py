"""Metrics on synthetic signals whose answers are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgdctl.sim.metrics import deterioration, regulation_metrics

#: Sampling-limited tolerance: one sample of the grid below.
DT = 1e-5


def test_exponential_decay_has_closed_form_metrics() -> None:
    a, e0, horizon = 50.0, -0.05, 0.2
    t = np.arange(0.0, horizon + DT / 2, DT)
    e = e0 * np.exp(-a * t)
    u = np.full_like(t, 2.0)
    m = regulation_metrics(t, e, u)
    assert m.max_overshoot == 0.0  # never crosses zero
    assert m.settling_time == pytest.approx(math.log(1 / 0.02) / a, abs=DT)  # |e| = 2 % |e0|
    tail = (np.exp(-a * 0.18) - np.exp(-a * 0.2)) / (a * 0.02) * abs(e0)  # mean over the last 10 %
    assert m.steady_state_error == pytest.approx(tail, rel=1e-3)
    assert m.sum_u2 == pytest.approx(4.0 * t.size)
    assert m.max_abs_u == 2.0
    assert m.int_u2 == pytest.approx(4.0 * horizon, rel=1e-12)
    assert m.int_e2 == pytest.approx(e0**2 / (2 * a) * (1 - math.exp(-2 * a * horizon)), rel=1e-6)
    assert m.sum_e2 == pytest.approx(float(np.sum(e**2)))


def test_overshoot_is_the_excursion_opposite_to_e0() -> None:
    t = np.arange(0.0, 1.0, 1e-4)
    w, zeta = 20.0, 0.2
    wd = w * math.sqrt(1 - zeta**2)
    e = -0.05 * np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    m = regulation_metrics(t, e, np.zeros_like(t))
    # Second-order step: peak excursion past 0 is |e0| exp(-zeta pi / sqrt(1 - zeta^2)).
    assert m.max_overshoot == pytest.approx(0.05 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=1e-4)


def test_never_settling_signal_reports_infinity() -> None:
    t = np.linspace(0.0, 1.0, 101)
    e = -0.05 * np.cos(40 * t)
    assert regulation_metrics(t, e, np.zeros_like(t)).settling_time == math.inf


def test_deterioration_percent() -> None:
    t = np.linspace(0.0, 1.0, 11)
    nominal = regulation_metrics(t, -0.05 * np.exp(-5 * t), np.ones_like(t))
    worse = regulation_metrics(t, -0.05 * np.exp(-5 * t), 2 * np.ones_like(t))
    det = deterioration(nominal, worse)
    assert det["sum_u2"] == pytest.approx(300.0)
    assert det["max_abs_u"] == pytest.approx(100.0)
    assert det["sum_e2"] == pytest.approx(0.0)
