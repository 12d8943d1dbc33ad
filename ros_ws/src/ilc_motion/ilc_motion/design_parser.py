"""The command line of scripts/analyze_convergence.py (:func:`build_parser`) and its
exit codes: 0 design OK, 2 flagged design, 1 bad arguments or configuration.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import NoReturn

from ilc_controller.laws import LAWS
from ilc_model.frequency_response import COHERENCE_THRESHOLD

from .experiment import PAPER_EXPERIMENT as DEFAULT_CONFIG
from .law_flags import add_law_flags
from .repo import REPO_ROOT
from .study_view import ALL_LAWS

__all__ = ['EXIT_OK', 'EXIT_ERROR', 'EXIT_FLAGGED', 'build_parser']

EXIT_OK, EXIT_ERROR, EXIT_FLAGGED = 0, 1, 2
DESCRIPTION = 'Convergence analysis of the ILC design before any trial runs.'
EPILOG = """\
Input: the experiment file (YAML, --config: an experiment's ``shared:`` / ``nodes:``, a
run's params.yaml, or per-node mappings), then the flags; --model-file and
--true-model-file: model files (YAML or pickle, ilc_model.model_file), or for
--true-model-file a measured frequency response (.npz of estimate_frequency_response.py).

Output: on stdout the learning circle (worst frequency [Hz]), the lifted spectral radius
rho and largest singular value sigma, the predicted converged max|e| [m] and last the
verdict (``design OK (...)``; a flagged verdict goes to stderr); --law all: a table of
every law; --plot: the learning-circle PNG; --json: verdict, lines and study (JSON).

Exit codes: 0 design OK (monotonic or asymptotically convergent); 1 bad arguments
(usage errors included) or configuration; 2 flagged design (divergent, or the sampled
learning circle > 1: transient growth on long trials).

Example:
  scripts/ros_env.sh python scripts/analyze_convergence.py --q-cutoff 100 --plot circle.png
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # usage errors exit 1: 2 means "flagged design"
        self.print_usage(sys.stderr)
        print(f'{self.prog}: error: {message}', file=sys.stderr)
        raise SystemExit(EXIT_ERROR)


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (usage errors exit 1: 2 means a flagged design)."""
    p = _Parser(
        description=DESCRIPTION, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter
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
    _add_analysis_args(p)
    add_law_flags(p)
    return p


def _add_analysis_args(p: argparse.ArgumentParser) -> None:
    """The law, model files, horizons and outputs of the analysis."""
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
