"""Agreement of a measurement with a reference, as gait validation studies
report it: bias, RMSE and the intraclass correlation ICC(2,1).

ICC(2,1) (Shrout & Fleiss 1979, Psychol. Bull. 86(2):420-428, case 2: every
target rated by the same k raters, raters a random sample; single rating,
absolute agreement), from the two-way ANOVA of an n x k table x_ij:

    BMS = k sum_i (xbar_i. - xbar)^2 / (n - 1)          between targets
    JMS = n sum_j (xbar_.j - xbar)^2 / (k - 1)          between raters (judges)
    EMS = sum_ij (x_ij - xbar_i. - xbar_.j + xbar)^2 / ((n - 1)(k - 1))
    ICC(2,1) = (BMS - EMS) / (BMS + (k - 1) EMS + k (JMS - EMS) / n)
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class MeanSquares:
    """The two-way ANOVA mean squares of an n x k rating table."""

    bms: float
    wms: float
    jms: float
    ems: float
    n: int
    k: int


def mean_squares(x: np.ndarray) -> MeanSquares:
    """BMS, WMS, JMS, EMS of an (n targets, k raters) table (Shrout & Fleiss Table 1)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 2 or x.shape[1] < 2:
        raise ValueError(f"ICC needs an (n >= 2, k >= 2) table, got shape {x.shape}")
    n, k = x.shape
    grand = x.mean()
    rows, cols = x.mean(axis=1), x.mean(axis=0)
    ss_between = k * float(((rows - grand) ** 2).sum())
    ss_judges = n * float(((cols - grand) ** 2).sum())
    ss_within = float(((x - rows[:, None]) ** 2).sum())
    ss_error = ss_within - ss_judges
    return MeanSquares(ss_between / (n - 1), ss_within / (n * (k - 1)), ss_judges / (k - 1),
                       ss_error / ((n - 1) * (k - 1)), n, k)


def icc_2_1(x: np.ndarray) -> float:
    """ICC(2,1) of an (n targets, k raters) table; NaN when the targets do not vary."""
    m = mean_squares(x)
    den = m.bms + (m.k - 1) * m.ems + m.k * (m.jms - m.ems) / m.n
    return (m.bms - m.ems) / den if den > 0 else math.nan


@dataclass(frozen=True)
class Agreement:
    """Measured vs reference over matched pairs."""

    n: int
    bias: float
    """mean(measured - reference)"""
    rmse: float
    icc: float
    """ICC(2,1) of the (measured, reference) pairs"""

    def as_dict(self) -> dict[str, float | int]:
        """The fields by name."""
        return asdict(self)


def agreement(measured: np.ndarray, reference: np.ndarray) -> Agreement:
    """Bias, RMSE and ICC(2,1) over the pairs where both are finite."""
    a, b = np.asarray(measured, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if not len(a):
        return Agreement(0, math.nan, math.nan, math.nan)
    d = a - b
    icc = icc_2_1(np.column_stack([a, b])) if len(a) >= 2 else math.nan
    return Agreement(len(a), float(d.mean()), float(np.sqrt((d * d).mean())), icc)
