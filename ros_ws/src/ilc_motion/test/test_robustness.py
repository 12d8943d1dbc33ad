"""Robustness study (ilc_controller.robustness): the per-sample draw depends on (seed, i)
only, divergence is found and counted as a direct loop over analyze_law counts it,
models that fail to build are counted apart, the process pool and a local dask cluster
give the same table, bad specs raise a clear error, and the command's exit codes.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ilc_controller.law_convergence import analyze_law
from ilc_controller.laws import LAW_SETTINGS, LAWS, make_law
from ilc_model.lti_section import control_system
from ilc_model.model_file import design_model_from_mapping
from ilc_controller.design_study import lifted_iteration
from ilc_controller.robustness import (StudyError, _models, draw_parameters,
                                       perturbed_document, run_chunk, run_study,
                                       study_from_mapping)

ROOT = Path(__file__).resolve().parents[4]
DT = 1e-3
N_LIFT = 60
#: the DC-motor position loop of scripts/config/studies/robustness_example.yaml
MODEL = {'plant': {'num': [0.0274], 'den': [8.87810e-12, 1.29136096e-05, 7.647908e-04, 0.0]},
         'controller': {'num': [0.1, 5.0], 'den': [0.001, 1.0]}}


def _spec(perturb: dict[str, Any], samples: int = 12, seed: int = 3, **more: Any) -> dict:
    return {'model': copy.deepcopy(MODEL), 'perturb': perturb, 'samples': samples,
            'seed': seed, 'dt': DT, **more}


def test_sample_parameters_depend_only_on_seed_and_index() -> None:
    study = study_from_mapping(_spec({'plant.num.0': {'relative': 0.2},
                                      'plant.den.1': {'normal': [1.3e-5, 1e-6]}}, samples=10))
    bigger = study_from_mapping(_spec({'plant.num.0': {'relative': 0.2},
                                       'plant.den.1': {'normal': [1.3e-5, 1e-6]}}, samples=999))
    forward = [draw_parameters(study, i) for i in range(10)]
    backward = [draw_parameters(bigger, i) for i in reversed(range(10))][::-1]
    assert forward == backward
    assert len(set(forward)) == 10                       # samples differ
    rng = np.random.default_rng([3, 7])
    assert forward[7] == (('plant.num.0', rng.uniform(0.0274 * 0.8, 0.0274 * 1.2)),
                          ('plant.den.1', rng.normal(1.3e-5, 1e-6)))
    other_seed = study_from_mapping(_spec({'plant.num.0': {'relative': 0.2},
                                           'plant.den.1': {'normal': [1.3e-5, 1e-6]}}, seed=4))
    assert draw_parameters(other_seed, 7) != forward[7]
    # a chunk of one sample gives what the whole run gives for it
    alone = run_chunk(study, DT, ('inverse',), N_LIFT, [7])[0]
    whole = run_chunk(study, DT, ('inverse',), N_LIFT, range(10))[7]
    assert alone == whole and alone.index == 7 and alone.params == forward[7]


def test_divergence_found_and_share_matches_a_direct_loop() -> None:
    """The motor constant off by up to 5.5 x: the gradient law (β from the nominal
    norm) diverges on the samples with the largest gains.
    """
    study = study_from_mapping(_spec({'plant.num.0': {'uniform': [0.01, 0.15]}}))
    result = run_study(study, laws=('gradient', 'inverse'), n_lift=N_LIFT, workers=1)
    nominal = design_model_from_mapping(MODEL, DT)
    for summary in result.summaries:
        law = make_law(summary.law, LAW_SETTINGS[summary.law](), nominal, DT)
        verdicts = []
        for i in range(study.samples):
            true = design_model_from_mapping(perturbed_document(study, draw_parameters(study, i)),
                                             DT)
            report = analyze_law(law, nominal, true, N_LIFT)
            assert report.true is not None
            verdicts.append(report.true.verdict)
        divergent = tuple(i for i, v in enumerate(verdicts) if v == 'divergent')
        assert summary.divergent == divergent
        assert summary.analysed == study.samples
        assert summary.share_converged == pytest.approx(1 - len(divergent) / study.samples)
        assert summary.monotonic == verdicts.count('monotonic')
    gradient = result.summaries[0]
    assert 0 < len(gradient.divergent) < study.samples
    assert gradient.worst_rho > 1.0 and gradient.worst_rho_sample in gradient.divergent
    assert not result.converges_everywhere
    assert 'gradient: divergent on' in result.table()


def test_models_that_fail_to_build_are_counted_apart() -> None:
    study = study_from_mapping(_spec({'controller.num.1': {'uniform': [5.0, 150.0]}}, samples=8))
    result = run_study(study, laws=('inverse',), n_lift=N_LIFT, workers=1)
    failed = [i for i, _ in result.build_failures]
    unstable = []
    for i in range(8):
        try:
            design_model_from_mapping(perturbed_document(study, draw_parameters(study, i)), DT)
        except ValueError:
            unstable.append(i)
    assert failed == unstable
    assert 0 < len(failed) < 8
    assert all('not stable' in reason for _, reason in result.build_failures)
    assert result.summaries[0].analysed == 8 - len(failed)
    assert not result.converges_everywhere


def test_model_free_is_analysed_through_its_excitation_trial() -> None:
    """On a linear model the time-reversal estimate is exact: M = I − β PᵀP."""
    true = design_model_from_mapping(MODEL, DT)
    law = make_law('model_free', LAW_SETTINGS['model_free'](step_size=25.0), None, DT)
    p = true.lifted(N_LIFT)
    m = lifted_iteration(law, _models(MODEL, DT, 'model', None).loop, N_LIFT)
    np.testing.assert_allclose(m, np.eye(N_LIFT) - 25.0 * p.T @ p, atol=1e-12)


def test_pd_type_learns_from_the_controller_output_of_the_true_model() -> None:
    """u_fb = C e with e = −P Δu: the controller's own response to the error."""
    import control
    loop = _models(MODEL, DT, 'model', None).loop
    assert loop.to_feedback is not None
    du = np.random.default_rng(0).standard_normal(N_LIFT)
    ctrl = control_system('c', MODEL['controller'], DT)
    e = -loop.to_output.forward(du)
    u_fb = control.forced_response(ctrl, T=np.arange(N_LIFT) * DT, U=e).outputs
    np.testing.assert_allclose(loop.to_feedback.forward(du), u_fb, atol=1e-9)
    bare = _models({'plant': {'num': [1.0], 'den': [0.01, 1.0]}}, DT, 'm', None).loop
    assert not bare.has_feedback


def test_rigid_slider_study_uses_the_projects_design_models() -> None:
    """A rigid_slider document: norm_optimal linearised along the trial (LTV, at rest
    here) as laws.default_model gives it, the others on the LTI loop; the result is what
    analyze_law gives with the nominal design and the perturbed true model.
    """
    from ilc_model.model_file import rigid_slider_source
    doc = {'model': {'rigid_slider': {'mass_kg': 0.3, 'coulomb_friction_n': 0.5},
                     'pd': {'kp_a_per_m': 207.8, 'kd_as_per_m': 4.1}},
           'perturb': {'rigid_slider.mass_kg': {'relative': 0.5}}, 'samples': 3, 'seed': 1,
           'dt': DT}
    study = study_from_mapping(doc)
    result = run_study(study, laws=('norm_optimal', 'pd_type'), n_lift=30, workers=1)
    for i in range(3):
        true = perturbed_document(study, draw_parameters(study, i))
        law = make_law('norm_optimal', LAW_SETTINGS['norm_optimal'](),
                       rigid_slider_source(study.model, DT, True), DT)
        want = analyze_law(law, rigid_slider_source(study.model, DT, False),
                           rigid_slider_source(true, DT, True), 30).true
        got = result.outcomes[i].results[0]
        assert got[0] == 'norm_optimal' and got[1] == want
    assert all(s.analysed == 3 for s in result.summaries)


def _listening_addresses() -> set[str]:
    """The addresses this process and its children listen on (TCP)."""
    import psutil
    me = psutil.Process()
    return {c.laddr.ip for p in [me, *me.children(recursive=True)]
            for c in p.net_connections('tcp') if c.status == psutil.CONN_LISTEN}


def test_pool_and_local_dask_cluster_give_the_same_table() -> None:
    distributed = pytest.importorskip('distributed')
    study = study_from_mapping(_spec({'plant.num.0': {'uniform': [0.01, 0.15]},
                                      'plant.den.1': {'relative': 0.2}}, samples=5,
                                     settings={'model_free': {'step_size': 25.0}}))
    serial = run_study(study, n_lift=30, workers=1)
    pool = run_study(study, n_lift=30, workers=2)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None, host='127.0.0.1') as cluster:
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        with distributed.Client(cluster) as client:
            workers = list(client.scheduler_info()['workers'])
        assert len(workers) == 2 and all(w.startswith('tcp://127.0.0.1:') for w in workers)
        assert _listening_addresses() <= {'127.0.0.1'}          # loopback only
        dask = run_study(study, n_lift=30, scheduler=cluster.scheduler_address)
    assert pool.table() == serial.table() == dask.table()
    assert pool.to_dict() == dask.to_dict()
    assert len(pool.summaries) == len(LAWS) and all(s.analysed == 5 for s in pool.summaries)


@pytest.mark.parametrize('change, words', [
    (lambda d: d.update(extra=1), "unknown keys ['extra']"),
    (lambda d: d.update(perturb={'plant.nom.0': {'relative': 0.1}}), "no 'plant.nom'"),
    (lambda d: d.update(perturb={'plant.num.3': {'relative': 0.1}}),
     "'plant.num.3' needs an index"),
    (lambda d: d.update(perturb={'plant.num': {'relative': 0.1}}), 'model.plant.num'),
    (lambda d: d.update(perturb={'plant.num.0': {'gauss': [0, 1]}}), 'perturb.plant.num.0'),
    (lambda d: d.update(perturb={'plant.num.0': {'uniform': [2, 1]}}), 'lo < hi'),
    (lambda d: d.update(perturb={'plant.num.0': {'normal': [1, 0]}}), 'std > 0'),
    (lambda d: d.update(perturb={'plant.den.3': {'relative': 0.1}}), 'non-zero nominal'),
    (lambda d: d.update(samples=0), 'samples must be an integer >= 1'),
    (lambda d: d.update(settings={'gradient': {'steps': 1}}), 'settings.gradient'),
    (lambda d: d.update(perturb={}), 'perturb must be a non-empty mapping'),
])
def test_bad_specs_raise_a_clear_error(change: Any, words: str) -> None:
    doc = _spec({'plant.num.0': {'relative': 0.1}})
    change(doc)
    with pytest.raises(StudyError, match='study') as info:
        study_from_mapping(doc)
    assert words in str(info.value)


def test_bad_runs_raise_a_clear_error() -> None:
    unstable = _spec({'plant.num.0': {'relative': 0.1}})
    unstable['model']['controller'] = {'num': [5.0, 5.0], 'den': [0.001, 1.0]}
    with pytest.raises(StudyError, match='nominal model: .*not stable'):
        run_study(study_from_mapping(unstable), workers=1)
    no_dt = _spec({'plant.num.0': {'relative': 0.1}})
    del no_dt['dt']
    with pytest.raises(StudyError, match='sample time dt'):
        run_study(study_from_mapping(no_dt), workers=1)
    with pytest.raises(StudyError, match='laws must be'):
        run_study(study_from_mapping(_spec({'plant.num.0': {'relative': 0.1}})), laws=['pid'])


def _command() -> Any:
    import ilc_motion.robustness_study
    return ilc_motion.robustness_study


def test_command_exit_codes_and_json(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    import yaml
    main = _command().main
    ok = tmp_path / 'ok.yaml'
    ok.write_text(yaml.safe_dump(_spec({'plant.num.0': {'relative': 0.1}}, samples=3)))
    out = tmp_path / 'out.json'
    assert main(['--study', str(ok), '--laws', 'inverse', '--n-lift', '30', '--workers', '1',
                 '--json', str(out)]) == 0
    assert 'every law converges on every model' in capsys.readouterr().out
    # a law flag (the learner's parameter name) overrides the study's settings
    assert main(['--study', str(ok), '--laws', 'inverse', '--n-lift', '30', '--workers', '1',
                 '--inverse-gain', '1.99', '--inverse-q-cutoff-hz', '0']) in (0, 2)
    base = study_from_mapping(_spec({'plant.num.0': {'relative': 0.1}}))
    flagged = _command().with_law_flags(base, {'inverse_gain': 1.5, 'kp': 0.5})
    assert flagged.law_settings('inverse').gain == 1.5
    assert flagged.law_settings('pd_type').kp == 0.5
    capsys.readouterr()
    data = json.loads(out.read_text())
    assert data['laws']['inverse']['analysed'] == 3 and len(data['outcomes']) == 3
    bad = tmp_path / 'diverges.yaml'
    bad.write_text(yaml.safe_dump(_spec({'plant.num.0': {'uniform': [0.01, 0.15]}})))
    assert main(['--study', str(bad), '--laws', 'gradient', '--n-lift', str(N_LIFT),
                 '--workers', '1']) == 2
    assert 'gradient: divergent on 3 model(s)' in capsys.readouterr().out
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text(yaml.safe_dump(_spec({'plant.numerator.0': {'relative': 0.1}})))
    assert main(['--study', str(wrong), '--workers', '1']) == 1
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and str(wrong) in err and 'plant.numerator' in err
    assert main(['--study', str(tmp_path / 'missing.yaml')]) == 1
    assert 'cannot read it' in capsys.readouterr().err
    with pytest.raises(SystemExit) as usage:   # 1, never the 2 of "a law diverges"
        main(['--no-such-option'])
    assert usage.value.code == 1
