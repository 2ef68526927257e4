"""Judges of lecture 00's design tests (Module 7, lecture 1, "Motion planning"): a trajectory built with the
answer's duration, sampled and held against the limits it must meet."""
from __future__ import annotations

import numpy as np

from tsidedu import trajectory
from tsidedu.grading.checks import check_value
from tsidedu.robots import Planar2R


def check_quintic_design(quintic_duration, h, v_max, a_max, rtol=1e-3):
    """The rest-to-rest quintic over h in the answer's tf keeps |qd| <= v_max, |qdd| <= a_max and reaches one."""
    tf = quintic_duration(h, v_max, a_max)
    assert np.ndim(tf) == 0 and tf > 0, f"quintic_duration must return one positive number, got {tf!r}"
    _, qd, qdd = trajectory.quintic(0.0, h, float(tf))(np.linspace(0.0, float(tf), 4001))
    where = f"(h={h:.4g} deg, v_max={v_max:.4g} deg/s, a_max={a_max:.4g} deg/s², your tf={float(tf):.4g} s)"
    peak_v, peak_a = np.abs(qd).max(), np.abs(qdd).max()
    assert peak_v <= v_max * (1 + rtol), f"the peak velocity {peak_v:.4g} deg/s exceeds v_max {where}"
    assert peak_a <= a_max * (1 + rtol), f"the peak acceleration {peak_a:.4g} deg/s² exceeds a_max {where}"
    check_value(max(peak_v / v_max, peak_a / a_max), 1.0, rtol=rtol,
                label=f"largest peak / limit {where}: a shorter tf also keeps the limits")


def check_line_design(line_duration, pA, pB, qd_max, rtol=0.01):
    """The 2R's joints along traj.line(pA, pB, T) for the answer's T peak at qd_max (elbow up)."""
    arm = Planar2R()
    T = line_duration(arm, np.array(pA, dtype=float), np.array(pB, dtype=float), qd_max)
    assert np.ndim(T) == 0 and T > 0, f"line_duration must return one positive number, got {T!r}"
    _, qd, _ = trajectory.joint_reference(arm, trajectory.line(pA, pB, float(T)), np.linspace(0.0, float(T), 401))
    where = f"(pA={np.round(pA, 3)}, pB={np.round(pB, 3)} m)"
    check_value(np.abs(qd).max(), qd_max, rtol=rtol, units="rad/s",
                label=f"largest joint speed with your T={float(T):.4g} s {where}")
