"""The joint fit's options (issue 22, item 5): the behaviour targets by kind,
the eyes-open condition averaged over noise seeds, and the reason a value
may sit at its bound. No simulation: the evaluations are an analytic stand-in
(as ``tests/test_fit_trust.py``), so the bookkeeping is tested exactly."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from declab.analysis.reference import ReferenceFrf
from declab.dec.human import HUMAN_SETS
from declab.dec.params import default_module_params
from declab.dec.physiology import edge_values, physiological_range
from declab.errors import ParameterError
from declab.fit_eval import Evaluation, Task
from declab.fit_params import FitParameter
from declab.identification import Condition, freiburg_conditions, identify
from declab.identification import evaluator as evaluator_module
from declab.identification.behaviour import TARGET_KINDS, behaviour_targets, parse_target_kinds
from declab.identification.bounds import (
    HUMAN_FIT_PARAMETERS,
    NEAR_BOUND,
    bound_lines,
    bound_reason,
    human_set_bounds,
    physiological_parameter,
)
from declab.identification.evaluator import merge_seeds
from declab.identification.report import identification_dict, summary_table
from declab.spec import load_spec
from fit_stubs import ONES, F, sip_spec

PRESETS = Path(__file__).resolve().parents[1] / "experiments"
KP, WEIGHT = "ankle.kp_mgh", "ankle.vision.gain"


def test_target_kinds_parse_and_unknown_names_list_the_known_ones() -> None:
    assert parse_target_kinds("amplitude, figures") == frozenset(TARGET_KINDS)
    assert parse_target_kinds("none") == frozenset() == parse_target_kinds("")
    with pytest.raises(ParameterError, match="amplitude, figures") as err:
        parse_target_kinds("amplitude,smell,ampltude", "--targets")
    assert err.value.field == "--targets" and err.value.value == "ampltude,smell"
    dip = load_spec(PRESETS / "prts_tilt_dip_1deg.toml")
    names = [t.name for t in behaviour_targets(dip, "figures")]
    assert names == ["fig3", "fig4"]
    amp = behaviour_targets(dip, "amplitude", cycles=2, amplitude_weight=0.5)
    assert [t.name for t in amp][-1] == "amplitude_8deg" and len(amp) == 4
    assert {t.weight for t in amp} == {0.5}
    assert amp[0].spec.stimuli[0].cycles == 2  # type: ignore[union-attr]
    assert behaviour_targets(dip, "none") == []
    with pytest.raises(ParameterError, match="target_cycles"):
        behaviour_targets(dip, "amplitude", cycles=1)
    with pytest.raises(ParameterError, match="figure_weight"):
        behaviour_targets(dip, "figures", figure_weight=-1.0)


def test_freiburg_eyes_open_seeds_default_to_the_spec_s_own() -> None:
    spec = load_spec(PRESETS / "prts_tilt_sip_1deg.toml")
    one = freiburg_conditions(spec)
    assert [c.seeds for c in one] == [(), ()]  # the default: one trial, as before
    two = freiburg_conditions(spec, eo_seeds=2)
    assert two[0].seeds == () and two[1].seeds == (spec.seed, spec.seed + 1)
    assert two[1].spec == one[1].spec
    with pytest.raises(ParameterError, match="eo_seeds"):
        freiburg_conditions(spec, eo_seeds=0)
    with pytest.raises(ParameterError, match="seeds"):
        Condition("x", spec, one[0].reference, ("leg",), (3, 3))


def _fake_run(task: Task) -> Evaluation:
    """Residuals linear in the two parameters plus a seed-dependent offset
    (the noise realisation) in the eyes-open condition."""
    ankle = task.spec["controller"]["modules"]["ankle"]
    kp, weight = float(ankle["kp_mgh"]), float(ankle["vision"]["gain"])
    noise = 0.01 * (int(task.spec["seed"]) % 5 + 1) if task.spec["vision"] == "open" else 0.0
    r = np.array([kp - 1.3, weight - 0.45 + noise, 0.3 * (kp - 1.3) - noise])
    h = (1.0 + noise) * ONES
    return Evaluation(False, r, {"leg": float(np.mean(np.abs(r)))}, {"leg": (F, h)})


def _identify(monkeypatch: pytest.MonkeyPatch, seeds: tuple[int, ...]) -> Any:
    monkeypatch.setattr(evaluator_module, "run_task", _fake_run)
    ref = {"leg": ReferenceFrf("analytic", "leg", F, np.ones(F.size), np.zeros(F.size))}
    conditions = [
        Condition("closed", sip_spec("closed"), ref, ("leg",)),
        Condition("open", sip_spec("open"), ref, ("leg",), seeds),
    ]
    return identify(conditions, [KP, WEIGHT], starts=1, max_evaluations=12, cycles=None)


def test_two_eyes_open_seeds_give_the_mean_of_the_two_single_seed_objectives(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    both = _identify(monkeypatch, (1, 2))
    first, second = _identify(monkeypatch, (1,)), _identify(monkeypatch, (2,))
    assert first.objective_before != second.objective_before  # the seeds differ
    mean = 0.5 * (first.objective_before + second.objective_before)
    assert both.objective_before == pytest.approx(mean, rel=1e-12)
    d1, d2 = first.scores_before["open"]["leg"], second.scores_before["open"]["leg"]
    assert both.scores_before["open"]["leg"] == pytest.approx(0.5 * (d1 + d2), rel=1e-12)
    assert both.scores_before["closed"] == first.scores_before["closed"]
    # no seeds (the spec's own, 7) is one trial: the same as naming that seed
    own, seven = _identify(monkeypatch, ()), _identify(monkeypatch, (7,))
    assert own.objective_before == seven.objective_before
    assert own.fitted == seven.fitted


def test_merged_seeds_scale_the_rows_average_the_frfs_and_fall_together() -> None:
    a = Evaluation(False, np.array([1.0, 2.0]), {"leg": 1.5}, {"leg": (F, ONES)})
    b = Evaluation(False, np.array([3.0, 0.0]), {"leg": 1.5}, {"leg": (F, 3.0 * ONES)})
    m = merge_seeds([a, b])
    assert m.residuals is not None
    assert 0.5 * float(m.residuals @ m.residuals) == pytest.approx(0.5 * (2.5 + 4.5))
    np.testing.assert_allclose(m.frfs["leg"][1], 2.0)
    assert merge_seeds([a]) is a
    assert merge_seeds([a, Evaluation(fell=True)]).fell


def _expected_near(body: str) -> set[str]:
    """The fitted parameters within 2 % of their range, read from the shipped
    set directly (the library's defaults in edge units and the table's rows)."""
    from declab.experiment import build_body
    from declab.spec import BodySpec

    joints = build_body(BodySpec.model_validate({"chain": body})).joint_names
    out = set()
    for name in HUMAN_FIT_PARAMETERS[body]:
        joint, _, key = name.partition(".")
        joint = joints[0] if joint == "*" else joint
        key = key.replace("*.", "tilt.")  # the lumped estimate delay: the tilt's
        value = edge_values(default_module_params(joint, joints.index(joint), body))[key]
        row = physiological_range(joint, key)
        assert row is not None
        span = row.upper - row.lower
        if min(value - row.lower, row.upper - value) < NEAR_BOUND * span:
            out.add(name)
    return out


@pytest.mark.parametrize("body", ["sip", "dip", "humanoid"])
def test_the_shipped_set_s_report_lists_exactly_the_values_near_a_bound_each_with_a_reason(
    body: str,
) -> None:
    assert set(HUMAN_FIT_PARAMETERS) <= set(HUMAN_SETS)
    rows = human_set_bounds(body)
    assert [r.name for r in rows] == HUMAN_FIT_PARAMETERS[body]
    near = {r.name for r in rows if r.near}
    assert near == _expected_near(body)
    if body == "dip":  # the seven values the issue lists
        assert near == {
            "ankle.passive_d_mgh",
            "ankle.servo_delay_ms",
            "ankle.tilt.gain",
            "*.tilt.threshold",
            "*.vision.delay_ms",
            "hip.*.delay_ms",
            "hip.tilt.gain",
        }
    if body == "sip":  # the refit of 2026-12-24 (the gravity gain held off its bound)
        assert near == {"*.vision.threshold", "*.vision.delay_ms"}
    for r in rows:
        if r.near:
            assert r.reason.startswith(f"{r.side} bound"), r
            assert "[" in r.reason  # the range's source
    lines = bound_lines(rows)
    assert len(lines) == len(near) and not any("NO REASON" in line for line in lines)


def test_a_fit_reports_the_reason_of_a_value_at_its_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    """A table bound with a note gives its reason; a bound the user set has
    none, and the table says so."""
    delay = physiological_parameter("ankle.servo_delay_ms")
    assert "physiological" in bound_reason(delay, 119.5)
    assert bound_reason(delay, 41.0) == ""  # no note on the 40 ms end
    assert bound_reason(FitParameter("ankle.servo_delay_ms", 50.0, 120.0), 119.5) == ""
    monkeypatch.setattr(evaluator_module, "run_task", _fake_run)
    ref = {"leg": ReferenceFrf("analytic", "leg", F, np.ones(F.size), np.zeros(F.size))}
    cond = [Condition("open", sip_spec("open"), ref, ("leg",))]
    # kp's optimum 1.3 lies above a user bound of 1.2: the fit ends on it
    params = [FitParameter(KP, 0.8, 1.2), physiological_parameter(WEIGHT)]
    result = identify(cond, params, starts=1, max_evaluations=12, cycles=None, regularisation=0)
    assert KP in result.near_bounds()
    assert result.bound_reasons() == {KP: ""}
    rows = {p["name"]: p for p in identification_dict(result)["parameters"]}
    assert rows[KP]["nearer_bound"] == "upper" and rows[KP]["bound_reason"] == ""
    assert rows[WEIGHT]["bound_reason"] == ""  # not near
    assert f"at bound: {KP}" in summary_table(result)
    assert "NO REASON RECORDED" in summary_table(result)
