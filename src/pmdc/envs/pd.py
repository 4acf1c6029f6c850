"""The remote site's PD controller (paper eq. 6) and the agent's gain action.

The agent does not move the remote arm itself: each step it picks the gains (Kp, Kd) of a PD
controller that runs at the remote site. Its action lives in ``[-1, 1]^2`` and is mapped
linearly onto the box ``[0, kp_max] x [0, kd_max]``.

Why the default box is ``Kp in [0, 60]``, ``Kd in [0, 5]``
-----------------------------------------------------------
FetchPush moves the gripper's mocap target by ``0.05 * a`` metres per step for an action
``a in [-1, 1]``. If the arm followed that target exactly, the loop with the PD law
``a = Kp*e + Kd*(e_t - e_{t-1})`` and a fixed operator would be

    e_{t+1} = (1 - c*(Kp + Kd)) * e_t + c*Kd * e_{t-1},      c = 0.05,

whose characteristic polynomial ``z^2 - (1 - c(Kp + Kd)) z - c Kd`` is stable (Jury) exactly when
``Kp > 0``, ``Kd < 1/c = 20`` and ``Kp + 2 Kd < 2/c = 40``. For the P loop alone
``x <- x + 0.05 Kp e`` that is ``0 < Kp < 40``, with dead-beat at ``Kp = 20``. The real arm lags
its target (about 0.6 of a commanded displacement arrives in the first 40 ms step), so it tolerates
more: after a 3.6 cm step of the operator, FetchPush's P loop settles up to ``Kp = 70`` and no
longer from 75 (with ``Kd = 5``: 60 and 65; ``Kd = 10``: 50 and 55), and the point-mass twin has
the same boundaries. ``python benchmarks/pd_stability.py`` prints them.

The default box is the rectangle of that measured region with ``Kd <= 5``: every gain pair in it
settles on both simulated arms (``pd_stability.py`` checks an 8 x 5 grid), so the agent cannot
destabilise the remote arm by itself, which is the safety the paper claims for PD-based adaptive
control. It reaches past the ideal loop's 40 because the best fixed gains without delay lie there
(``pmdc tune-pd``: ``Kp`` 50-60 on both arms), and it still spans slow (``Kp ~ 5``) to nearly
oscillating behaviour for the agent to schedule between. A larger ``Kd`` buys nothing measurable
here (the tuned error grows with it) and shrinks the stable ``Kp`` range. The paper's public
code allowed ``[-80, 80]`` for each gain, a box whose negative gains and ``Kp >= 75`` make the
loop diverge; pass a wider :class:`GainBounds` to study that.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: FetchPush scales an action in [-1, 1] to this many metres of mocap displacement per step.
FETCH_DISPLACEMENT_PER_ACTION = 0.05


@dataclass(frozen=True, kw_only=True)
class GainBounds:
    """Upper bounds of the non-negative PD gains the agent may choose.

    Attributes:
        kp_max: largest proportional gain (per metre of error).
        kd_max: largest derivative gain (per metre of error change per step).
    """

    kp_max: float = 60.0
    kd_max: float = 5.0

    def __post_init__(self) -> None:
        for name in ("kp_max", "kd_max"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")

    @property
    def high(self) -> np.ndarray:
        """``[kp_max, kd_max]`` as an array."""
        return np.array([self.kp_max, self.kd_max], dtype=np.float64)

    def gains_from_action(self, action: np.ndarray) -> np.ndarray:
        """Map an agent action in ``[-1, 1]^2`` to ``[Kp, Kd]``; -1 gives 0, +1 the bound.

        Values outside ``[-1, 1]`` are clipped, as Gymnasium's ``ClipAction`` would.
        """
        unit = (np.clip(action, -1.0, 1.0) + 1.0) / 2.0
        return unit * self.high

    def action_from_gains(self, kp: float, kd: float) -> np.ndarray:
        """Inverse of :meth:`gains_from_action`: the agent action that applies ``(kp, kd)``.

        Raises:
            ValueError: if a gain lies outside ``[0, bound]``.
        """
        gains = np.array([kp, kd], dtype=np.float64)
        for name, value, bound in (("kp", kp, self.kp_max), ("kd", kd, self.kd_max)):
            if not np.isfinite(value) or not 0.0 <= value <= bound:
                raise ValueError(f"{name} must be in [0, {bound:g}], got {value!r}")
        return (2.0 * gains / self.high - 1.0).astype(np.float32)


def pd_action(error: np.ndarray, previous_error: np.ndarray, kp: float, kd: float) -> np.ndarray:
    """The remote PD law of eq. 6, ``a = Kp*e + Kd*(e - e_prev)``, clipped to ``[-1, 1]``.

    Args:
        error: ``e = x_L - x_R`` (eq. 5's vector), as the remote site measures it this step.
        previous_error: the same error one step earlier (equal to ``error`` at reset).
        kp: proportional gain.
        kd: derivative gain, applied to the per-step change of the error.

    Returns:
        The 3-D displacement command in FetchPush's action range.
    """
    return np.clip(kp * error + kd * (error - previous_error), -1.0, 1.0)
