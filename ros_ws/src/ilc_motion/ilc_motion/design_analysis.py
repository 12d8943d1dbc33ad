r"""Convergence analysis of the ILC design before any trial runs.

    scripts/ros_env.sh python scripts/analyze_convergence.py \\
        [--config scripts/config/default_experiment.yaml] [--lead 0] [--q-cutoff 100] \\
        [--model flexible] [--plot out.png]

Prints the paper's learning circle (continuous, eq. 23, and sampled with the ZOH,
the lead z^λ and the backward difference) with its worst frequency, the lifted
spectral radius ρ and largest singular value σ of Q(I − L P) on a short horizon, the
verdict and the predicted converged max|e| on the default experiment (linear model),
and optionally draws the learning-circle (Nyquist) plot as a PNG.

Settings: the nodes' declared defaults (their ParamSpecs, the paper's experiment:
rigid Table-1 plant, printer profile, PD-type ILC from the PD output), then the
overrides of ``--config`` (default: scripts/config/default_experiment.yaml if it
exists): an experiment file (``shared:`` and ``nodes:``), a run's params.yaml, or keys
``slider_sim:``, ``pd_controller:``, ``ilc_learner:``, ``trajectory_server:``, each a
mapping of parameters, optionally under ``ros__parameters:``; other keys are ignored),
then the command-line flags.

:func:`analyze` returns a :class:`DesignAnalysis` (text, verdict, flagged, the report
object; its plot is drawn separately); :func:`main` is the command.

Exit code: 0 for a monotonic or asymptotically convergent design, 2 for a flagged
design (divergent, or sampled learning circle > 1: transient growth on long trials),
1 for bad arguments or configuration.
"""

from __future__ import annotations

import argparse
import difflib
import math
import sys
from pathlib import Path
from dataclasses import dataclass, field, fields
from typing import Any, Callable, Sequence

import numpy as np

from ilc_controller.convergence import (ConvergenceReport, analyze_convergence, analyze_law,
                                        default_frequency_grid, law_frequency_gain,
                                        measured_learning_circle)
from ilc_model.frequency_response import COHERENCE_THRESHOLD, FrequencyResponse
from ilc_controller.ilc import ILCSettings
from ilc_model.model_file import rigid_slider_document
from ilc_model.pd_loop import FrictionLinearisation, closed_loop_lti
from ilc_controller.laws import LAWS, LTV_LAWS, make_law, settings_from_params
from ilc_motion_common import topics
from ilc_motion_common.params import BUILTIN_PARAMETERS, flat_parameters, joint_values
from ilc_model.disturbance import Disturbance
from ilc_model.slider import FlexibleParams, LinearFrictionPlant, RigidParams
from trajectory_server.trajectory_server_node import build_reference

from .experiment import PAPER_EXPERIMENT as DEFAULT_CONFIG
from .experiment import SHARED_PARAMETERS, node_defaults
from .law_flags import add_law_flags, law_overrides
from .repo import REPO_ROOT
from .study_view import ALL_LAWS, study_analysis, uses_study

EXIT_OK, EXIT_ERROR, EXIT_FLAGGED = 0, 1, 2

#: The nodes whose parameters describe the design (their defaults: the nodes' ParamSpecs).
DESIGN_NODES = ('slider_sim', 'pd_controller', 'ilc_learner', 'trajectory_server')


class ConfigError(Exception):
    """Bad configuration or argument (exit code 1)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # usage errors exit 1: 2 means "flagged design"
        self.print_usage(sys.stderr)
        print(f'{self.prog}: error: {message}', file=sys.stderr)
        raise SystemExit(EXIT_ERROR)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        description=__doc__.split('\n\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        '--config',
        type=Path,
        default=None,
        help='experiment YAML with per-node overrides (default: '
        f'{DEFAULT_CONFIG.relative_to(REPO_ROOT)} if it exists)',
    )
    p.add_argument(
        '--model', choices=('rigid', 'flexible'), help='design plant (default: slider_sim.model)'
    )
    p.add_argument('--dt', type=float, help='sample time [s] (default: dt_s)')
    p.add_argument('--pd-kp', type=float, help='PD Kp [A/m] (default: pd_controller.kp_a_per_m)')
    p.add_argument('--pd-kd', type=float, help='PD Kd [A s/m] (default: pd_controller.kd_as_per_m)')
    p.add_argument(
        '--signal',
        choices=('feedback', 'error'),
        help='learning signal (default: ilc_learner.learning_signal)',
    )
    p.add_argument('--kp', type=float, help='ILC proportional gain (default: ilc_learner.kp)')
    p.add_argument('--kd', type=float, help='ILC derivative gain [s] (default: ilc_learner.kd_s)')
    p.add_argument(
        '--lead', type=int, help='ILC phase lead [samples] (default: ilc_learner.lead_samples)'
    )
    p.add_argument(
        '--q-cutoff',
        type=float,
        help='Q-filter cut-off [Hz], 0 = none (default: ilc_learner.q_cutoff_hz)',
    )
    p.add_argument(
        '--q-order',
        type=int,
        help='Q-filter Butterworth order per pass (default: ilc_learner.q_order)',
    )
    p.add_argument(
        '--disturbance-force',
        type=float,
        help='repeating step force [N] (default: slider_sim.disturbance_force_n)',
    )
    p.add_argument(
        '--disturbance-start',
        type=float,
        help='its start [s] (default: slider_sim.disturbance_start_s)',
    )
    p.add_argument('--n-lift', type=int, default=400, help='lifted horizon [samples] (default 400)')
    p.add_argument(
        '--max-iterations',
        type=int,
        default=300,
        help='cap of the whole-trial iteration for the predicted error (default 300)',
    )
    p.add_argument(
        '--no-predict',
        action='store_true',
        help='skip the whole-trial iteration (predicted converged error)',
    )
    p.add_argument(
        '--law',
        choices=LAWS + (ALL_LAWS,),
        help='learning law (default: ilc_learner.law of the config, else pd_type); all: the '
        'design study of every law (a table)',
    )
    p.add_argument(
        '--model-file',
        type=Path,
        default=None,
        help='design model file (YAML or pickle) of the law (default: '
        'ilc_learner.model_file, else the rigid slider with the configured slider_sim '
        'parameters and PD, as a run of this configuration gives the learner); a plant '
        '(and controller) file: the design study of the law on it (--dt: its sample time)',
    )
    p.add_argument(
        '--true-model-file',
        type=Path,
        default=None,
        help='"true" model file to predict the convergence for (default: the '
        'configured slider_sim plant and PD); a measured frequency response (.npz, '
        'scripts/estimate_frequency_response.py): the learning circle on it where coherent',
    )
    p.add_argument(
        '--min-coherence',
        type=float,
        default=COHERENCE_THRESHOLD,
        help='a measured frequency response (--true-model-file F.npz) is used where its '
        f'coherence is >= this (default {COHERENCE_THRESHOLD:g})',
    )
    p.add_argument(
        '--law-iterations',
        type=int,
        default=10,
        help='trials of the numpy closed loop (friction included) the law is run for '
        'the predicted error (default 10)',
    )
    p.add_argument('--plot', type=Path, default=None, help='write the learning-circle plot (PNG)')
    p.add_argument('--noise-std-m', type=float, default=None,
                   help='measurement noise sigma [m] for the predicted noise floor of each law '
                   '(design study; default: slider_sim.noise_std_m)')
    p.add_argument('--json', type=Path, default=None,
                   help='write the verdict, the report lines and the design study (JSON)')
    add_law_flags(p)
    return p


def load_config(path: Path | None) -> dict[str, dict[str, Any]]:
    """Defaults merged with the per-node overrides of ``path`` (None: the default
    experiment file if it exists).
    """
    merged = {node: node_defaults(node) for node in DESIGN_NODES}
    explicit = path is not None
    path = path if explicit else DEFAULT_CONFIG
    if not path.is_file():
        if explicit:
            raise ConfigError(f'config file {path} not found')
        return merged
    from .yaml_values import load_yaml   # numbers as run_experiment reads them
    try:
        data = load_yaml(path.read_text(), str(path)) or {}
    except OSError as exc:
        raise ConfigError(f'cannot read {path}: {exc}') from None
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: top level must be a mapping of node names')
    shared = data.get('shared') if isinstance(data.get('shared'), dict) else {}
    if isinstance(data.get('nodes'), dict):  # an experiment file or a run's params.yaml
        data = data['nodes']
    for key, value in shared.items():  # an experiment's shared quantities: every node's
        for node in SHARED_PARAMETERS.get(key, ()):
            if node in merged:
                merged[node][key] = value
    for node in DESIGN_NODES:
        section = data.get(node)
        if section is None:
            continue
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            section = section['ros__parameters']
        if not isinstance(section, dict):
            raise ConfigError(f'{path}: {node}: must be a mapping of parameters')
        section = flat_parameters(section)  # gantry_x: {mass_kg: ..} -> gantry_x.mass_kg
        known = set(merged[node]) | BUILTIN_PARAMETERS
        unknown = sorted(key for key in set(section) - known
                         if key.rpartition('.')[2] not in known)  # '<joint>.<name>'
        if unknown:
            hints = []
            for key in unknown:
                close = difflib.get_close_matches(key, sorted(known), n=1)
                hints.append(f'{node}.{key}' + (f' (did you mean {close[0]}?)' if close else ''))
            raise ConfigError(
                f'{path}: unknown parameter(s) {", ".join(hints)}: the node does '
                'not declare them, so they would be analysed as the default'
            )
        for key, value in section.items():
            merged[node][key] = value
    return merged


def design_joints(cfg: dict[str, dict[str, Any]]) -> list[tuple[str, dict[str, dict[str, Any]]]]:
    """(joint, that joint's configuration) for each joint of ``cfg`` (slider_sim's
    ``joint_names``): every node's values with the joint's ``<joint>.<name>`` applied
    (:func:`ilc_motion_common.params.joint_values`).
    """
    names = cfg['slider_sim'].get('joint_names') or [topics.SLIDER_JOINT]
    return [(str(joint), {node: joint_values(values, str(joint))
                          for node, values in cfg.items()}) for joint in names]


def _num(cfg: dict[str, Any], key: str, node: str) -> float:
    value = cfg[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f'{node}.{key} must be a finite number, got {value!r}')
    return float(value)


def _plant_fields(params: type, sim: dict[str, Any]) -> dict[str, float]:
    """The slider_sim parameters named as the fields of ``params`` (RigidParams,
    FlexibleParams), each checked as a finite number.
    """
    return {f.name: _num(sim, f.name, 'slider_sim') for f in fields(params)}


def resolve(args: argparse.Namespace) -> dict[str, Any]:
    """The design to analyse (the first joint's; :func:`resolve_joints` for every
    joint): plant, dt, PD gains, ILC settings, reference, disturbance.
    """
    return resolve_joints(args)[0][1]


def resolve_joints(args: argparse.Namespace) -> list[tuple[str, dict[str, Any]]]:
    """(joint, :func:`resolve`'s design of that joint) for each joint, in order."""
    return [(joint, _resolve_one(cfg, args))
            for joint, cfg in design_joints(load_config(args.config))]


def _resolve_one(cfg: dict[str, dict[str, Any]], args: argparse.Namespace) -> dict[str, Any]:
    """One joint's design from its configuration (``cfg``: node -> values)."""
    sim, pd, il, tr = (
        cfg['slider_sim'],
        cfg['pd_controller'],
        cfg['ilc_learner'],
        cfg['trajectory_server'],
    )
    il.update(law_overrides(args))
    overrides = [
        (sim, 'model', args.model),
        (sim, 'dt_s', args.dt),
        (pd, 'kp_a_per_m', args.pd_kp),
        (pd, 'kd_as_per_m', args.pd_kd),
        (il, 'learning_signal', args.signal),
        (il, 'kp', args.kp),
        (il, 'kd_s', args.kd),
        (il, 'lead_samples', args.lead),
        (il, 'q_cutoff_hz', args.q_cutoff),
        (il, 'q_order', args.q_order),
        (sim, 'disturbance_force_n', args.disturbance_force),
        (sim, 'disturbance_start_s', args.disturbance_start),
    ]
    for section, key, value in overrides:
        if value is not None:
            section[key] = value
    try:
        dt = _num(sim, 'dt_s', 'slider_sim')
        rigid = RigidParams(**_plant_fields(RigidParams, sim))
        model = sim['model']
        if model == 'rigid':
            plant = LinearFrictionPlant.rigid(rigid)
        elif model == 'flexible':
            flex = FlexibleParams(**_plant_fields(FlexibleParams, sim))
            plant = LinearFrictionPlant.flexible(rigid, flex)
        else:
            raise ConfigError(f"slider_sim.model must be 'rigid' or 'flexible', got {model!r}")
        settings = ILCSettings(
            kp=_num(il, 'kp', 'ilc_learner'),
            kd_s=_num(il, 'kd_s', 'ilc_learner'),
            lead_samples=il['lead_samples'],
            learning_signal=il['learning_signal'],
            q_cutoff_hz=_num(il, 'q_cutoff_hz', 'ilc_learner'),
            q_order=il['q_order'],
        ).validate(dt)
        force = _num(sim, 'disturbance_force_n', 'slider_sim')
        disturbance = (
            Disturbance(force, _num(sim, 'disturbance_start_s', 'slider_sim')) if force else None
        )
        # the reference as trajectory_server builds it, on the plant's dt
        reference = build_reference({**tr, 'dt_s': dt})
        pd_kp, pd_kd = (
            _num(pd, 'kp_a_per_m', 'pd_controller'),
            _num(pd, 'kd_as_per_m', 'pd_controller'),
        )
        # the design model a run of this configuration gives the learner without a
        # model_file (ilc_motion.design_model): the rigid slider with these parameters
        design_document = rigid_slider_document(sim, pd)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if args.n_lift < 4:
        raise ConfigError(f'--n-lift must be >= 4, got {args.n_lift}')
    law = args.law or il.get('law', 'pd_type')
    model_file = args.model_file or (Path(il['model_file']) if il.get('model_file') else None)
    if law not in ('pd_type', ALL_LAWS):
        try:
            law_settings = settings_from_params(law, il)
        except (ValueError, KeyError) as exc:
            raise ConfigError(f'ilc_learner: {exc}') from None
    else:
        law_settings = settings
    return {
        'plant': plant,
        'model': model,
        'dt': dt,
        'pd_kp': pd_kp,
        'pd_kd': pd_kd,
        'settings': settings,
        'reference': reference,
        'disturbance': disturbance,
        'initial_position_m': _num(sim, 'initial_position_m', 'slider_sim'),
        'law': law,
        'law_settings': law_settings,
        'model_file': model_file,
        'design_document': design_document,
        'true_model_file': args.true_model_file,
        'current_limit_a': float(il.get('current_limit_a', 0.0) or 0.0),
        'learner': il,
        'noise_std_m': float(args.noise_std_m if args.noise_std_m is not None
                             else sim.get('noise_std_m', 0.0) or 0.0),
    }


def plot_learning_circle(
    report: ConvergenceReport, path: Path, title: str, measured: Any = None
) -> None:
    """Nyquist plot of the (Q-weighted) learning map against the unit circle centred
    at 1, and |Q||1 − ·| over frequency, as a PNG; ``measured``: (freqs [Hz], map,
    curve) of ``convergence.measured_learning_circle``, drawn as points.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fs, fc = report.freqs_sampled_hz, report.freqs_continuous_hz
    qs = report.sampled_curve / np.maximum(np.abs(1.0 - report.sampled_map), 1e-300)
    qc = report.continuous_curve / np.maximum(np.abs(1.0 - report.continuous_map), 1e-300)
    # zero-phase Q: |1 − X| = |Q||1 − map| with X = 1 − |Q|(1 − map); X = map without Q
    xs = 1.0 - qs * (1.0 - report.sampled_map)
    xc = 1.0 - qc * (1.0 - report.continuous_map)
    q_note = '' if report.q_cutoff_hz == 0 else f' (Q {report.q_cutoff_hz:g} Hz folded in)'

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 5.6))
    th = np.linspace(0, 2 * np.pi, 400)
    ax.fill(1 + np.cos(th), np.sin(th), color='tab:green', alpha=0.08)
    ax.plot(
        1 + np.cos(th), np.sin(th), color='tab:green', lw=1.2, label='learning circle |1 − X| = 1'
    )
    ax.plot(xc.real, xc.imag, color='tab:blue', lw=1.6, label=f'continuous  X = Gc·H{q_note}')
    ax.plot(
        xs.real,
        xs.imag,
        color='tab:red',
        lw=1.6,
        label=f'sampled  X = z^{report.lead_samples}·L·P{q_note}, 0 … Nyquist',
    )
    i_s = int(np.argmax(report.sampled_curve))
    i_c = int(np.argmax(report.continuous_curve))
    ax.plot(xs.real[i_s], xs.imag[i_s], 'o', color='tab:red', ms=7)
    ax.annotate(
        f' worst sampled: {report.circle_sampled:.3f}\n at {report.circle_sampled_hz:.4g} Hz',
        (xs.real[i_s], xs.imag[i_s]),
        color='tab:red',
        fontsize=9,
    )
    ax.plot(xc.real[i_c], xc.imag[i_c], 's', color='tab:blue', ms=6)
    ax.annotate(
        f' worst continuous: {report.circle_continuous:.3f}\n'
        f' at {report.circle_continuous_hz:.4g} Hz',
        (xc.real[i_c], xc.imag[i_c]),
        color='tab:blue',
        fontsize=9,
        xytext=(0, -28),
        textcoords='offset points',
    )
    ax.plot([1], [0], '+', color='tab:green', ms=10)
    if measured is not None and measured[0].size:
        fm, mm, cm = measured
        xm = 1.0 - cm / np.maximum(np.abs(1.0 - mm), 1e-300) * (1.0 - mm)
        ax.plot(xm.real, xm.imag, '.', color='k', ms=4, label='measured (coherent) X')
        ax2.semilogx(fm, cm, '.', color='k', ms=4, label='measured |Q|²|1 − L·P̂|')
    pts = np.concatenate([xs, xc, [0, 2, 1 + 1j, 1 - 1j]])
    pts = pts[np.abs(pts) < 10]
    pad = 0.15
    ax.set_xlim(min(pts.real.min(), 0) - pad, max(pts.real.max(), 2) + pad)
    ax.set_ylim(min(pts.imag.min(), -1) - pad, max(pts.imag.max(), 1) + pad)
    ax.set_aspect('equal', adjustable='box')
    ax.axhline(0, color='0.8', lw=0.8)
    ax.axvline(0, color='0.8', lw=0.8)
    ax.set_xlabel('Re X')
    ax.set_ylabel('Im X')
    ax.set_title('Nyquist plane: convergence where X stays inside the circle')
    ax.legend(loc='lower left', fontsize=8)
    ax.grid(alpha=0.3)

    ax2.semilogx(
        fc[fc > 0],
        report.continuous_curve[fc > 0],
        color='tab:blue',
        label='continuous |Q||1 − Gc·H|',
    )
    ax2.semilogx(
        fs[fs > 0], report.sampled_curve[fs > 0], color='tab:red', label='sampled |Q|²|1 − L·P|'
    )
    ax2.axhline(1.0, color='k', ls='--', lw=1, label='1 (convergence bound)')
    ax2.axvline(fs.max(), color='0.5', ls=':', lw=1, label=f'Nyquist {fs.max():g} Hz')
    ax2.plot(report.circle_sampled_hz, report.circle_sampled, 'o', color='tab:red')
    ax2.set_xlim(1e-2, fc.max())
    ax2.set_ylim(
        0,
        max(
            1.2,
            1.1 * float(np.max(report.sampled_curve)),
            1.1 * float(np.max(report.continuous_curve)),
        ),
    )
    ax2.set_xlabel('frequency [Hz]')
    ax2.set_ylabel('per-iteration error gain')
    ax2.set_title(
        f'verdict: {report.verdict}'
        + (' + transient growth' if report.transient_growth else '')
        + f'\nlifted N = {report.n_lift}: ρ = {report.rho:.3f}, σ_max = {report.sigma_max:.3f}'
    )
    ax2.legend(loc='upper left', fontsize=8)
    ax2.grid(alpha=0.3, which='both')
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


@dataclass
class DesignAnalysis:
    """The result of the analysis (as python-control returns analysis objects and draws
    them separately): the report text, the verdict, whether it flags the design, and the
    report object of :mod:`ilc_controller.convergence` it came from.

    Attributes:
        lines: the report, one line each (what the command prints on stdout).
        flagged: the design must not be run as is (divergent, or growth on long trials).
        verdict: ``design OK (<verdict>)`` or ``FLAGGED design (<why>): ...``.
        report: the ConvergenceReport (pd_type) or LawReport (other laws).
    """

    lines: list[str]
    flagged: bool
    verdict: str
    report: Any
    _plot: Callable[[Path], None] | None = field(default=None, repr=False)

    @property
    def text(self) -> str:
        """The report and the verdict, as the command prints them."""
        return '\n'.join(self.lines + [self.verdict]) + '\n'

    @property
    def can_plot(self) -> bool:
        return self._plot is not None

    def plot(self, path: Path) -> None:
        """Draw the analysis (learning circle, predicted errors) as a PNG at ``path``."""
        if self._plot is not None:
            self._plot(Path(path))


def analyze(args: argparse.Namespace) -> DesignAnalysis:
    """Analyse the design ``args`` describes (see :func:`build_parser`), joint by joint
    (the laws are decoupled: each joint's loop alone; a force coupling between the
    joints is not in the analysis).

    Raises:
        ConfigError: bad configuration or argument.
    """
    results = [(joint, _analyze_one(d, args)) for joint, d in resolve_joints(args)]
    if len(results) == 1:
        return results[0][1]
    lines: list[str] = []
    for joint, res in results:
        lines += [f'joint {joint}:'] + [f'  {sub}' for line in res.lines
                                        for sub in line.splitlines()]
    flagged = [(joint, res) for joint, res in results if res.flagged]
    if flagged:
        verdict = 'FLAGGED design: ' + '; '.join(f'joint {j}: {r.verdict}' for j, r in flagged)
    else:
        verdict = 'design OK (' + '; '.join(
            f'{joint}: {res.verdict.removeprefix("design OK (").removesuffix(")")}'
            for joint, res in results) + ')'

    def plot(path: Path) -> None:
        """One plot per joint: ``<stem>_<joint><suffix>`` next to ``path``."""
        for joint, res in results:
            res.plot(path.with_name(f'{path.stem}_{joint}{path.suffix}'))
    return DesignAnalysis(lines, bool(flagged), verdict, [res.report for _, res in results],
                          plot if any(res.can_plot for _, res in results) else None)


def _analyze_one(d: dict[str, Any], args: argparse.Namespace) -> DesignAnalysis:
    """The analysis of one joint's design ``d`` (:func:`resolve`)."""
    if uses_study(d):
        return study_analysis(d, args, DesignAnalysis, ConfigError)
    if d['law'] != 'pd_type':
        return analyze_other_law(d, args)
    s = d['settings']
    report = analyze_convergence(
        d['plant'],
        d['dt'],
        d['pd_kp'],
        d['pd_kd'],
        s,
        n_lift=args.n_lift,
        reference=d['reference'],
        disturbance=d['disturbance'],
        initial_position_m=d['initial_position_m'],
        predict=not args.no_predict,
        max_iterations=args.max_iterations,
    )
    lines = [
        f'design plant: {d["model"]} (linear part), dt = {d["dt"]:g} s, '
        f'PD Kp = {d["pd_kp"]:g} A/m, Kd = {d["pd_kd"]:g} A s/m; '
        f'ILC kp = {s.kp:g}, kd = {s.kd_s:g}, lead = {s.lead_samples}, '
        f'signal = {s.learning_signal}, Q = {s.q_cutoff_hz:g} Hz (order {s.q_order})',
        report.summary(),
    ]
    title = (
        f'{d["model"]} plant, PD {d["pd_kp"]:g}/{d["pd_kd"]:g}, ILC from {s.learning_signal}: '
        f'kp {s.kp:g}, kd {s.kd_s:g} s, lead {s.lead_samples}, '
        f'Q {"none" if s.q_cutoff_hz == 0 else f"{s.q_cutoff_hz:g} Hz"}'
    )
    measured = None
    if d['true_model_file'] is not None:
        true_model = _load_true_model(d, None)
        if not isinstance(true_model, FrequencyResponse):
            lines.append(
                'note: pd_type uses --true-model-file only as a measured frequency response'
            )
        else:
            try:
                measured = measured_learning_circle(s, true_model, args.min_coherence)
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
            lines.append(_measured_line(true_model, measured[0], measured[2], args))
    grows = measured is not None and measured[0].size and float(np.max(measured[2])) > 1.0
    if report.flagged or grows:
        why = 'divergent' if report.verdict == 'divergent' else 'transient growth'
        why = why if report.flagged else 'measured learning circle > 1'
        verdict = (
            f'FLAGGED design ({why}): do not run it as is; add a lead of >= '
            f'{report.relative_degree} sample(s) and/or a Q-filter'
        )
    else:
        verdict = f'design OK ({report.verdict})'
    return DesignAnalysis(
        lines,
        bool(report.flagged or grows),
        verdict,
        report,
        lambda path: plot_learning_circle(report, path, title, measured),
    )


def _load_true_model(d: dict[str, Any], law: str | None) -> Any:
    """The --true-model-file: a measured FrequencyResponse or a model (ConfigError)."""
    from ilc_model.model_file import load_analysis_model

    try:
        return load_analysis_model(d['true_model_file'], d['dt'], law in LTV_LAWS)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _measured_line(frf: Any, f: np.ndarray, curve: np.ndarray, args: Any) -> str:
    """The report line of a learning circle on the measured (coherent) frequencies."""
    head = (
        f'learning circle on the measured response ({frf.name}; coherence >= '
        f'{args.min_coherence:g}: {f.size} of {frf.freqs_hz.size} frequencies'
    )
    if not f.size:
        return head + '): none coherent, nothing to check'
    i = int(np.argmax(curve))
    return (
        head + f', {f.min():.3g} .. {f.max():.3g} Hz): max = {float(curve[i]):.6f} at '
        f'{f[i]:.4g} Hz'
    )


def write_json(result: DesignAnalysis, path: Path) -> None:
    """The verdict, the report lines and (a design study) its data as JSON at ``path``."""
    import json
    data: dict[str, Any] = {'verdict': result.verdict, 'flagged': result.flagged,
                            'lines': result.lines}
    if hasattr(result.report, 'to_dict'):
        data['study'] = result.report.to_dict()
    Path(path).write_text(json.dumps(data, indent=2, allow_nan=False) + '\n')


def main(argv: Sequence[str] | None = None) -> int:
    """The command: print the analysis, draw it with --plot; exit 0 (OK), 2 (flagged)
    or 1 (bad configuration).
    """
    args = build_parser().parse_args(argv)
    try:
        result = analyze(args)
    except ConfigError as exc:
        print(f'analyze_convergence: error: {exc}', file=sys.stderr)
        return EXIT_ERROR
    print('\n'.join(result.lines))
    if args.json is not None:
        write_json(result, args.json)
        print(f'JSON written to {args.json}')
    if args.plot is not None and result.can_plot:
        result.plot(args.plot)
        print(f'plot written to {args.plot}')
    if result.flagged:
        print(result.verdict, file=sys.stderr)
        return EXIT_FLAGGED
    print(result.verdict)
    return EXIT_OK


def analyze_other_law(d: dict[str, Any], args: argparse.Namespace) -> DesignAnalysis:
    """Analysis of a model-based law: lifted iteration for the design model and the
    true one (the configured plant, or --true-model-file), and the law run on the
    numpy closed loop of the configured plant (friction, disturbance included).
    """
    from ilc_model.model_file import rigid_slider_source
    from ilc_controller.laws import model_from_file
    from ilc_controller.pd import PDController
    from ilc_controller.closed_loop import simulate_closed_loop
    from ilc_model.simulation import SliderSimulation

    dt, name = d['dt'], d['law']
    try:
        if d['model_file'] is not None:
            design = model_from_file(name, d['model_file'], dt)
            design_text = f'model file {d["model_file"]}'
        else:
            doc = d['design_document']
            design = rigid_slider_source(doc, dt, name in LTV_LAWS, 'the configured rigid slider')
            design_text = (
                f'rigid slider of the configured slider_sim (mass '
                f'{doc["rigid_slider"]["mass_kg"]:g} kg), PD {doc["pd"]["kp_a_per_m"]:g}/'
                f'{doc["pd"]["kd_as_per_m"]:g}'
            )
        if getattr(design, 'ltv', False):
            design_text += ', friction linearised along each trial (LTV)'
        limit = d['current_limit_a'] if d['current_limit_a'] > 0 else math.inf
        law = make_law(name, d['law_settings'], design, dt, limit)
        if d['true_model_file'] is not None:
            true_model = _load_true_model(d, name)
        elif getattr(design, 'ltv', False):
            true_model = FrictionLinearisation(d['plant'], dt, d['pd_kp'], d['pd_kd'])
        else:
            true_model = closed_loop_lti(d['plant'], dt, d['pd_kp'], d['pd_kd'])
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    ref = d['reference']
    n = min(args.n_lift, ref.n)
    rd = np.asarray(ref.velocity, float)
    moving = np.flatnonzero(rd != 0.0)
    i0 = max(0, min((int(moving[0]) if moving.size else 0) - 10, ref.n - n))
    lti_design = design if not getattr(design, 'ltv', False) else None
    measured = true_model if isinstance(true_model, FrequencyResponse) else None
    report = analyze_law(
        make_law(name, d['law_settings'], design, dt),
        lti_design or design,
        None if measured is not None else true_model,
        n,
        v=rd[i0 : i0 + n],
    )
    configured = f'{d["model"]} (configured, PD {d["pd_kp"]:g}/{d["pd_kd"]:g})'
    lines = [
        f'learning law {name} ({d["law_settings"]}); design model: {design_text}; true plant: '
        f'{d["true_model_file"] or configured}; '
        f'dt = {dt:g} s; window from t = {i0 * dt:g} s',
        report.summary(),
    ]
    freq = None
    if measured is not None and getattr(design, 'ltv', False):
        lines.append(
            'learning circle on the measured response: not for an LTV design model '
            '(friction linearised along each trial); give an LTI model_file'
        )
    elif measured is not None:
        f = measured.freqs_hz[measured.reliable(args.min_coherence)]
        if f.size:
            freq = (f, law_frequency_gain(law, design, f), law_frequency_gain(law, measured, f))
        lines.append(_measured_line(measured, f, np.abs(freq[2]) if freq else f, args))
    elif not getattr(design, 'ltv', False) and not isinstance(true_model, FrictionLinearisation):
        f = default_frequency_grid(dt)
        freq = (f, law_frequency_gain(law, design, f), law_frequency_gain(law, true_model, f))
        for label, lam in (('design', freq[1]), ('true', freq[2])):
            i = int(np.argmax(np.abs(lam)))
            lines.append(
                f'learning circle (stationary, long trial), {label} model: max |lambda| = '
                f'{float(np.abs(lam[i])):.6f} at {f[i]:.4g} Hz'
            )
    else:
        lines.append(
            'learning circle: not drawn for an LTV design model (friction linearised '
            'along each trial); see the lifted figures and the prediction'
        )
    peaks: list[float] = []
    if not args.no_predict:
        sim = SliderSimulation(
            d['plant'], dt, disturbance=d['disturbance'], initial_position_m=d['initial_position_m']
        )
        pd = PDController(d['pd_kp'], d['pd_kd'])
        du = np.zeros(ref.n)
        for k in range(args.law_iterations + 1):
            trial = simulate_closed_loop(sim, ref, pd, du, trial=k)
            peaks.append(float(np.max(np.abs(trial['e']))))
            if k == args.law_iterations or not math.isfinite(peaks[-1]) or peaks[-1] > 1.0:
                break
            du = law.update(du, trial)
        lines.append(
            f'predicted max|e| on the numpy closed loop ({d["model"]} plant, Coulomb '
            f'friction and disturbance included), trials 0..{len(peaks) - 1}: '
            + ', '.join(f'{x:.3e}' for x in peaks)
            + ' m'
        )
    diverged = len(peaks) > 1 and (not math.isfinite(peaks[-1]) or peaks[-1] > peaks[0])
    circle = freq is not None and float(np.max(np.abs(freq[2]))) > 1.0 + 1e-9
    flagged = bool(report.flagged or diverged or circle)
    if flagged:
        why = (
            'the lifted iteration diverges'
            if report.flagged
            else 'the predicted error grows'
            if diverged
            else 'learning circle > 1 for the true model: growth on long trials'
        )
        verdict = f'FLAGGED design ({why}): do not run it as is'
    else:
        verdict = f'design OK ({(report.true or report.design).verdict})'
    plot = None
    if peaks or freq is not None:

        def plot(path: Path) -> None:
            plot_law(name, freq, peaks, path, measured is not None)

    return DesignAnalysis(lines, flagged, verdict, report, plot)


def plot_law(
    name: str, freq: Any, peaks: list[float], path: Path, measured: bool = False
) -> None:
    """The stationary learning circle (design and true model, when LTI; ``measured``:
    the true one is a measured response, drawn at its coherent frequencies) and the
    predicted max|e| per trial of a model-based law, as a PNG.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    ax = axes[0]
    if freq is not None:
        f, lam_d, lam_t = freq
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(1 + np.cos(th), np.sin(th), color='tab:green', label='|1 − X| = 1')
        ax.plot((1 - lam_d).real, (1 - lam_d).imag, color='tab:blue', label='X = 1 − λ, design')
        ax.plot(
            (1 - lam_t).real,
            (1 - lam_t).imag,
            '.' if measured else '-',
            color='tab:red',
            label='X = 1 − λ, measured (coherent)' if measured else 'X = 1 − λ, true',
        )
        ax.set_aspect('equal', adjustable='datalim')
        ax.set_title('learning circle (stationary): inside = converging')
        ax.legend(fontsize=8)
    else:
        ax.text(
            0.5,
            0.5,
            'LTV design model:\nno stationary learning circle',
            ha='center',
            va='center',
            transform=ax.transAxes,
        )
    ax.grid(alpha=0.3)
    ax = axes[1]
    if peaks:
        ax.semilogy(range(len(peaks)), peaks, 'o-')
    ax.set_xlabel('trial')
    ax.set_ylabel('max |e| [m]')
    ax.set_title(f'{name}: predicted on the numpy closed loop')
    ax.grid(alpha=0.3, which='both')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
