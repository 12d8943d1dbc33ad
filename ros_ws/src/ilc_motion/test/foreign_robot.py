"""A robot that is not the slider: its own simulator, gains, stamp jitter and drops.

A carriage of ``mass_kg`` with viscous and (smoothed) Coulomb friction under a
JointTrajectoryController-like PD in N (``p``, ``d``) that adds the trajectory's
effort sampled one update ahead, run on the driver's own 1 kHz clock (0.3 ms off the
trial's start). Its /joint_states: one message per tick, stamped at the tick plus a
uniform jitter of ±``jitter_s``, ``drop_fraction`` of them dropped at random and one
``gap_s`` gap at a random place inside the trial. Nothing here is ilc-motion's: the
plant, the loop and the bag's flaws are this module's.

``offline_loop`` iterates replay → record → learn with scripts/learn_from_bag.py as a
user would (the NEXT.yaml it writes is the next trial, its stamp the next start) and
returns the robot's true max|e| per iteration (measured from the simulator's state,
not from the bag).

    scripts/ros_env.sh python ros_ws/src/ilc_motion/test/foreign_robot.py      # prints the table
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

MS = 1_000_000
START = 1_700_000_000 * 1_000_000_000 + 123_456_789   # first trial's start [ns]


@dataclass(frozen=True)
class ForeignRobot:
    """The carriage [kg, N·s/m, N], its PD [N/m, N·s/m] and its driver's flaws [s]."""

    mass_kg: float = 0.8
    viscous_ns_per_m: float = 4.0
    coulomb_n: float = 0.8
    p: float = 3000.0
    d: float = 60.0
    dt: float = 0.001
    substeps: int = 10
    jitter_s: float = 0.0
    drop_fraction: float = 0.0
    gap_s: float = 0.0

    def run(self, traj: Any, reference: tuple[np.ndarray, np.ndarray], seed: int
            ) -> tuple[list[tuple[int, np.ndarray, np.ndarray]], float]:
        """One trial of ``traj`` (jtc_bags.Trajectory, started at its stamp) from rest at
        its first point: the /joint_states [(stamp ns, positions, velocities)] and the
        true max|r − y| [m] over the reference (r, ṙ) (N,) at the driver's ticks.
        """
        rng = np.random.default_rng(seed)
        r_ref, rd_ref = reference
        n = r_ref.size
        t_pts = traj.tfs_ns * 1e-9
        pos, vel = traj.positions[:, 0], traj.velocities[:, 0]
        eff = traj.effort[:, 0]
        y, v = float(pos[0]), 0.0
        t0 = traj.start_ns - 20 * MS + 300_000
        ticks = n + 60
        gap_at = rng.uniform(0.1, 0.9) * (n * self.dt) if self.gap_s > 0 else -1.0
        states, worst = [], 0.0
        h = self.dt / self.substeps
        for i in range(ticks):
            tick = t0 + i * MS
            tau = (tick - traj.start_ns) * 1e-9
            if 0.0 <= tau <= (n - 1) * self.dt:
                worst = max(worst, abs(_hermite(tau, self.dt, r_ref, rd_ref) - y))
            in_gap = gap_at <= tau < gap_at + self.gap_s
            if not in_gap and rng.uniform() >= self.drop_fraction:
                stamp = tick + int(round(rng.uniform(-self.jitter_s, self.jitter_s) * 1e9))
                states.append((stamp, np.array([y]), np.array([v])))
            r = float(np.interp(tau, t_pts, pos)) if tau >= 0 else float(pos[0])
            rd = float(np.interp(tau, t_pts, vel)) if tau >= 0 else 0.0
            ff = float(np.interp(tau + self.dt, t_pts, eff)) if tau + self.dt >= 0 else 0.0
            u = self.p * (r - y) + self.d * (rd - v) + ff
            for _ in range(self.substeps):
                friction = self.viscous_ns_per_m * v + self.coulomb_n * np.tanh(v / 1e-3)
                v += h * (u - friction) / self.mass_kg
                y += h * v
        return states, worst


def _hermite(tau: float, dt: float, r: np.ndarray, rd: np.ndarray) -> float:
    """The reference at ``tau`` [s]: cubic Hermite through (r, ṙ) on n·dt."""
    i = min(int(tau / dt), r.size - 2)
    s = tau / dt - i
    h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
    h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
    return float(h00 * r[i] + h10 * dt * rd[i] + h01 * r[i + 1] + h11 * dt * rd[i + 1])


def offline_loop(robot: ForeignRobot, workdir: Path, iterations: int = 10,
                 extra: Sequence[str] = ()) -> list[float]:
    """Trial 0 (PD alone) then ``iterations`` learned trials, each recorded as a bag
    and learned by learn_from_bag (gains, kd_s = m/d, max gap 60 ms on the command
    line, plus ``extra``); the true max|e| [m] of every trial.
    """
    import ilc_motion.learn_from_bag as lfb
    from ilc_controller.jtc_trial import trial_command
    from ilc_motion.jtc_bags import Trajectory, trajectory_from_yaml
    from test_jtc_learn_from_bag import reference_rows, trial_bag
    dt, r, rd, rdd = reference_rows()
    cmd = trial_command(['slider'], dt, r, rd, rdd, np.zeros_like(r), release_s=0.2)
    traj = Trajectory(START, 0, ('slider',), np.round(cmd.time_s * 1e9).astype(np.int64),
                      cmd.positions, cmd.velocities, cmd.accelerations, cmd.effort)
    flags = ['--jtc-p', str(robot.p), '--jtc-d', str(robot.d),
             '--kd-s', str(robot.mass_kg / robot.d), '--max-gap-s', '0.06', *extra]
    peaks = []
    for k in range(iterations + 1):
        states, peak = robot.run(traj, (r[0], rd[0]), seed=k)
        peaks.append(peak)
        if k == iterations:
            break
        here = workdir / f'trial_{k}'
        here.mkdir(parents=True)
        bag = trial_bag(here, traj, states)
        out = here / 'next'
        code = lfb.main([str(bag), '--out', str(out), *flags])
        if code != 0:
            raise RuntimeError(f'learn_from_bag exit {code} on trial {k}')
        traj = trajectory_from_yaml(out.with_name('next.yaml'))
    return peaks


JITTERED = dict(jitter_s=0.0002, drop_fraction=0.01, gap_s=0.05)


def main() -> int:
    import contextlib
    import io
    import tempfile
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, robot, extra in (
                ('clean', ForeignRobot(), ()),
                ('jittered', ForeignRobot(**JITTERED), ()),
                ('jittered, --stamp-grid stamps', ForeignRobot(**JITTERED),
                 ('--stamp-grid', 'stamps'))):
            with contextlib.redirect_stdout(io.StringIO()):
                rows[name] = offline_loop(robot, Path(tmp) / name.split(',')[0]
                                          / str(len(extra)), extra=extra)
    names = list(rows)
    print('trial | ' + ' | '.join(f'{n} max|e| [m]' for n in names))
    for k in range(len(rows[names[0]])):
        print(f'{k:5d} | ' + ' | '.join(f'{rows[n][k]:.3e}' for n in names))
    print('best  | ' + ' | '.join(f'{min(rows[n][1:]):.3e}' for n in names))
    return 0


if __name__ == '__main__':
    sys.exit(main())
