"""The design check before any trial: the convergence analysis
(:mod:`ilc_motion.design_analysis`, the code of scripts/analyze_convergence.py) run in
the orchestrator's process on the run's effective parameters (params.yaml). The verdict
is read from its result object; the text goes to ``convergence.txt``, the plot to
``convergence.png`` (for a design that runs: after the trials, off the start-up path).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from rich.markup import escape

from .errors import DesignRefused, ExperimentError


def check_design(config: Any, run_dir: Path, console: Any,
                 learning: bool = True) -> Callable[[], None] | None:
    """Analyse the design of ``run_dir/params.yaml`` unless ``config.design_check`` is
    'off', the run is PD only or its learner disabled (``learning`` false: Δu = 0,
    nothing to analyse). The model-free law (and a user's model file) get the design
    study of analyze_convergence (``study_view``).

    Returns:
        for a design that is run: the writer of ``convergence.png`` (about 1 s of
        matplotlib, which the start of the graph need not wait for: the orchestrator
        calls it after the trials); None when there is nothing to plot.
    Raises:
        DesignRefused: the analysis flags the design and design_check is 'refuse'
            (its plot is written first).
        ExperimentError: the analysis could not run (bad configuration, a failure).
    """
    if config.design_check == 'off' or config.pd_only or not learning:
        return None
    from .design_analysis import analyze
    from .design_parser import build_parser
    text_path, plot_path = run_dir / 'convergence.txt', run_dir / 'convergence.png'
    from .experiment import PARAMS_FILE
    args = build_parser().parse_args(['--config', str(run_dir / PARAMS_FILE)])
    try:
        result = analyze(args)
    except Exception as exc:  # noqa: BLE001 - any failure of the analysis stops the run
        text_path.write_text(f'analyze_convergence: error: {exc}\n')
        raise ExperimentError(f'convergence analysis failed: {exc}') from exc
    text = '\n'.join(list(result.lines) + [result.verdict]) + '\n'
    text_path.write_text(text)

    def write_plot() -> None:
        """convergence.png, noted at the end of convergence.txt (a failure is printed,
        never raised: it runs in the orchestrator's clean-up too).
        """
        try:
            result.plot(plot_path)
            with open(text_path, 'a') as handle:
                handle.write(f'plot written to {plot_path}\n')
        except Exception as exc:  # noqa: BLE001 - the plot is an extra, not the verdict
            plot_path.unlink(missing_ok=True)   # never a 0-byte or half-written figure
            console.print(f'[yellow]convergence.png not written: {escape(repr(exc))}[/]')

    plot = write_plot if result.can_plot else None
    if not result.flagged:
        console.print(f'convergence analysis: {escape(result.verdict)} '
                      f'(convergence.txt; convergence.png after the trials)')
        return plot
    if plot is not None:
        plot()
    console.print(escape(text.rstrip()), style='yellow')
    if config.design_check == 'refuse':
        raise DesignRefused(
            'the convergence analysis flags this ILC design (see above and '
            f'{text_path}); change the gains, lead or Q-filter, '
            'or pass --allow-unsafe-design to run it anyway')
    console.print('[yellow]warning: running a flagged ILC design '
                  '(--allow-unsafe-design)[/]')
    return None
