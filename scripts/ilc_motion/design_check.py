"""The design check before any trial: the convergence analysis
(:mod:`ilc_motion.design_analysis`, the code of scripts/analyze_convergence.py) run in
the orchestrator's process on the run's effective parameters (params.yaml). The verdict
is read from its result object; the text goes to ``convergence.txt``, the plot to
``convergence.png``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from rich.markup import escape

from .errors import DesignRefused, ExperimentError


def check_design(config: Any, run_dir: Path, console: Any) -> None:
    """Analyse the design of ``run_dir/params.yaml`` unless ``config.design_check`` is
    'off' or the run is PD only.

    Raises:
        DesignRefused: the analysis flags the design and design_check is 'refuse'.
        ExperimentError: the analysis could not run (bad configuration, a failure).
    """
    if config.design_check == 'off' or config.pd_only:
        return
    from .design_analysis import analyze, build_parser
    text_path, plot_path = run_dir / 'convergence.txt', run_dir / 'convergence.png'
    args = build_parser().parse_args(['--config', str(run_dir / 'params.yaml')])
    try:
        result = analyze(args)
        lines = list(result.lines)
        if result.can_plot:
            result.plot(plot_path)
            lines.append(f'plot written to {plot_path}')
    except Exception as exc:  # noqa: BLE001 - any failure of the analysis stops the run
        text_path.write_text(f'analyze_convergence: error: {exc}\n')
        raise ExperimentError(f'convergence analysis failed: {exc}') from exc
    text = '\n'.join(lines + [result.verdict]) + '\n'
    text_path.write_text(text)
    if not result.flagged:
        console.print(f'convergence analysis: {escape(result.verdict)} '
                      f'(convergence.txt, convergence.png)')
        return
    console.print(escape(text.rstrip()), style='yellow')
    if config.design_check == 'refuse':
        raise DesignRefused(
            'the convergence analysis flags this ILC design (see above and '
            f'{text_path}); change the gains, lead or Q-filter, '
            'or pass --allow-unsafe-design to run it anyway')
    console.print('[yellow]warning: running a flagged ILC design '
                  '(--allow-unsafe-design)[/]')
