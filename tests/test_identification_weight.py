"""A condition's weight in the joint fit (issue 22): :attr:`Condition.weight`
scales its residual rows by ``sqrt(w)``, so the objective counts it ``w``
times without simulating it again (``--ec-weight`` of ``declab fit``). No
simulation: the evaluations are an analytic stand-in (as
``tests/test_identification_options.py``), so the bookkeeping is exact."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from declab.analysis.reference import ReferenceFrf
from declab.cli import main
from declab.errors import ParameterError
from declab.fit_eval import FALL_PENALTY, Evaluation, Task
from declab.identification import Condition, freiburg_conditions, identify
from declab.identification import evaluator as evaluator_module
from declab.identification.evaluator import JointEvaluator
from declab.identification.report import identification_dict, summary_table
from declab.spec import load_spec
from fit_stubs import ONES, F, sip_spec

PRESETS = Path(__file__).resolve().parents[1] / "experiments"
SIP = str(PRESETS / "prts_tilt_sip_1deg.toml")
KP, GAIN = "ankle.kp_mgh", "ankle.vision.gain"
REF = {"leg": ReferenceFrf("analytic", "leg", F, np.ones(F.size), np.zeros(F.size))}


class _Counting:
    """Residuals linear in the two parameters, the conditions' optima apart
    (so the weight moves the fit); counts the trials per vision."""

    def __init__(self) -> None:
        self.runs: Counter[str] = Counter()

    def __call__(self, task: Task) -> Evaluation:
        ankle = task.spec["controller"]["modules"]["ankle"]
        kp, gain = float(ankle["kp_mgh"]), float(ankle["vision"]["gain"])
        vision = str(task.spec["vision"])
        self.runs[vision] += 1
        shift = 0.0 if vision == "closed" else 0.1
        r = np.array([kp - 1.3 - shift, gain - 0.45 + shift, 0.3 * (kp - 1.3) + shift])
        return Evaluation(False, r, {"leg": float(np.mean(np.abs(r)))}, {"leg": (F, ONES)})


def _fit(monkeypatch: pytest.MonkeyPatch, conditions: list[Condition]) -> tuple[Any, Counter[str]]:
    run = _Counting()
    monkeypatch.setattr(evaluator_module, "run_task", run)
    result = identify(conditions, [KP, GAIN], starts=1, max_evaluations=12, cycles=None)
    return result, run.runs


def test_weight_two_is_the_condition_listed_twice_simulated_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    closed = Condition("ec", sip_spec("closed"), REF, ("leg",))
    open_ = Condition("eo", sip_spec("open"), REF, ("leg",))
    twice, run_twice = _fit(
        monkeypatch, [closed, Condition("ec2", closed.spec, REF, ("leg",)), open_]
    )
    weighted, run_w = _fit(
        monkeypatch, [Condition("ec", closed.spec, REF, ("leg",), weight=2.0), open_]
    )
    plain, _ = _fit(monkeypatch, [closed, open_])
    assert weighted.objective_before == pytest.approx(twice.objective_before, rel=1e-12, abs=0)
    assert weighted.objective_before != pytest.approx(plain.objective_before)
    assert weighted.objective_after == pytest.approx(twice.objective_after, rel=1e-9)
    for name, value in twice.fitted.items():
        assert weighted.fitted[name] == pytest.approx(value, rel=1e-6)
    # the weighted trial ran once per point; listed twice, twice
    assert run_w["closed"] == run_w["open"] == weighted.n_evaluations
    assert run_twice["closed"] == 2 * run_twice["open"]
    # the scores stay each condition's own distance, unweighted
    assert weighted.scores_before["ec"] == twice.scores_before["ec"]
    assert weighted.condition_weights == {"ec": 2.0, "eo": 1.0}
    assert identification_dict(weighted)["condition_weights"] == {"ec": 2.0, "eo": 1.0}
    rows = [line.split() for line in summary_table(weighted).splitlines()]
    assert next(r for r in rows if r[:2] == ["ec", "leg"])[-1] == "2"
    assert next(r for r in rows if r[:2] == ["eo", "leg"])[-1] == "1"


def test_weighted_rows_scale_by_sqrt_w_a_fall_too_and_count_once_in_the_intervals() -> None:
    ev = JointEvaluator(
        lambda _x: [], 2, None, None, 10, lambda _x: np.zeros(0), weights=[4.0, 1.0]
    )
    ev.sizes = [2, 3]
    ok = Evaluation(False, np.array([1.0, -2.0]), {"leg": 1.5}, {"leg": (F, ONES)})
    other = Evaluation(False, np.array([1.0, 1.0, 1.0]), {"leg": 1.0}, {"leg": (F, ONES)})
    np.testing.assert_array_equal(ev.residuals([ok, other]), [2.0, -4.0, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(
        ev.residuals([Evaluation(fell=True), other])[:2], [2 * FALL_PENALTY] * 2
    )
    assert ev.independent_rows == 5  # rows counted once, not weight times
    assert ev.objective(np.zeros(2), [ok, other]) == pytest.approx(0.5 * (4 * 5.0 + 3.0))


@pytest.mark.parametrize("bad", [0.0, -1.0, 10.5, math.nan, math.inf, True, "2"])
def test_bad_weights_are_refused_by_name(bad: Any) -> None:
    with pytest.raises(ParameterError, match=r"\(0, 10\]") as err:
        Condition("ec", sip_spec("closed"), REF, ("leg",), weight=bad)
    assert err.value.field == "conditions.ec.weight"
    spec = load_spec(SIP)
    with pytest.raises(ParameterError) as err:
        freiburg_conditions(spec, ec_weight=bad)
    assert err.value.field == "ec_weight"


def test_freiburg_ec_weight_weights_the_eyes_closed_condition_alone() -> None:
    spec = load_spec(SIP)
    assert [c.weight for c in freiburg_conditions(spec)] == [1.0, 1.0]
    ec, eo = freiburg_conditions(spec, ec_weight=2)
    assert (ec.name, ec.weight, eo.weight) == ("ec_1deg", 2.0, 1.0)
    assert isinstance(ec.weight, float)
    assert Condition("x", ec.spec, ec.reference, ("leg",), weight=10).weight == 10


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--ec-weight", "2"], "--ec-weight = 2.0 is invalid: allowed with --vision"),
        (["--vision", "open", "--ec-weight", "2"], "1 unless --vision includes closed"),
        (["--vision", "closed", "--ec-weight", "0"], "--ec-weight = 0.0"),
        (["--vision", "closed", "--ec-weight", "11"], "(0, 10]"),
        (["--vision", "closed", "--ec-weight", "nan"], "--ec-weight = nan"),
    ],
)
def test_bad_ec_weights_are_refused_by_the_cli_by_name(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["fit", SIP, "--param", KP, *args]) == 2
    assert message in capsys.readouterr().err


def test_the_cli_ec_weight_reaches_the_fit(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _Counting()
    monkeypatch.setattr(evaluator_module, "run_task", run)
    args = ["fit", SIP, "--vision", "closed,open", "--param", KP, "--param", GAIN]
    args += ["--ec-weight", "2.5", "--max-evals", "4", "--starts", "1", "--workers", "1"]
    args += ["--cycles", "2", "--out", str(tmp_path), "--name", "w"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["ec_weight"] == 2.5
    assert out["condition_weights"] == {"ec_1deg": 2.5, "eo_1deg": 1.0}
    assert out["conditions"] == ["ec_1deg", "eo_1deg"]
    assert run.runs["closed"] == run.runs["open"] == out["n_evaluations"]
    report = json.loads((tmp_path / "w_identification.json").read_text())
    assert report["condition_weights"] == out["condition_weights"]
