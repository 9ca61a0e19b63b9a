"""The up/down jump criterion of a swept-sine linearity plot.

At one force level the up and down sweeps *jump* (the signature of a
multi-valued frequency response) when they disagree by more than

* ``u_tol`` (relative) in amplitude: |u_up - u_down| / max(u_up, u_down), or
* ``f_tol`` half-power half-bandwidths zeta f in resonance frequency:
  |f_up - f_down| / (zeta (f_up + f_down)/2), with zeta the HB damping ratio
  (``ZETA_UNKNOWN`` where unknown, at least ``ZETA_MIN``).

One criterion for the simulated plots (``physics.linearity.flag_jumps``,
tolerances from ``physics.sweep.SweepSettings``, whose defaults are the
constants here) and for measured ones (``learn.measured``: amplitude only,
the damping ratio of a measured plot is unknown).
"""

from __future__ import annotations

import numpy as np

#: default relative up/down amplitude difference that flags a jump [-]
JUMP_U_TOL = 0.05
#: default up/down resonance-frequency difference that flags a jump, in zeta f [-]
JUMP_F_TOL = 1.0
#: damping ratio [-] used where the HB one is unknown (NaN)
ZETA_UNKNOWN = 1e-3
#: smallest damping ratio [-] of the frequency criterion
ZETA_MIN = 1e-4


def up_down_jump(u_up, u_down, u_tol: float, f_up=None, f_down=None, zeta=None, f_tol=None) -> np.ndarray:
    """Jump flags (bool array, shape of the inputs) of paired up/down levels.

    u_up, u_down [m]: amplitudes; u_tol [-]. With ``f_tol`` [-] also the
    frequency criterion on f_up, f_down [Hz] and zeta [-] (NaN: unknown).
    A level with a non-finite difference is not flagged.
    """
    u_up, u_down = np.asarray(u_up, float), np.asarray(u_down, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        du = np.abs(u_up - u_down) / np.maximum(u_up, u_down)
        jump = du > u_tol
        ok = np.isfinite(du)
        if f_tol is not None:
            f_up, f_down = np.asarray(f_up, float), np.asarray(f_down, float)
            z = np.maximum(np.nan_to_num(np.asarray(zeta, float), nan=ZETA_UNKNOWN), ZETA_MIN)
            df = np.abs(f_up - f_down) / (z * 0.5 * (f_up + f_down))
            jump |= df > f_tol
            ok &= np.isfinite(df)
    return jump & ok
