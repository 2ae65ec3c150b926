"""The biped through the experiment spec: ``body.chain = "biped"``, stimuli with a
``plane``, the weight shift, the five presets, ``run_experiment`` and the REST API."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from declab.biped.experiment import check_biped_spec
from declab.errors import ParameterError
from declab.experiment import run_experiment
from declab.protocols.registry import stimulus_from_record, stimulus_from_spec
from declab.protocols.weight_shift import WeightShift
from declab.server import create_app
from declab.server.settings import Settings
from declab.spec import ExperimentSpec, PushSpec, load_spec
from serverproc import wait_for_jobs

warnings.filterwarnings("ignore", module="numba")
EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
PRESETS = (
    "biped_fig3_tilt",
    "biped_fig4_trunk_lean",
    "biped_frontal_tilt",
    "biped_lateral_push",
    "biped_weight_shift",
)


def _spec(**overrides: Any) -> ExperimentSpec:
    """A short biped trial: a small frontal push at the pelvis."""
    raw: dict[str, Any] = {
        "name": "biped-test",
        "duration_s": 1.0,
        "body": {"chain": "biped"},
        "controller": {"parameter_set": "paper"},
        "stimuli": [
            {
                "protocol": "push",
                "plane": "frontal",
                "amplitude_n": 30.0,
                "duration_ms": 100.0,
                "start_s": 0.2,
                "link": "pelvis",
                "height_m": 0.08,
            }
        ],
    }
    raw.update(overrides)
    return ExperimentSpec.model_validate(raw)


@pytest.mark.parametrize("name", PRESETS)
def test_biped_presets_validate_and_build(name: str) -> None:
    spec = load_spec(EXPERIMENTS / f"{name}.toml")
    assert spec.body.chain == "biped" and spec.controller.parameter_set == "paper"
    check_biped_spec(spec)  # modules, stimuli and planes fit the biped


def test_a_sagittal_spec_stores_no_plane() -> None:
    """Existing presets dump (and so store) exactly what they did: ``plane`` is
    left out when sagittal."""
    spec = load_spec(EXPERIMENTS / "paper_fig3_tilt.toml")
    assert "plane" not in spec.model_dump(mode="json")["stimuli"][0]
    frontal = _spec().model_dump(mode="json")["stimuli"][0]
    assert frontal["plane"] == "frontal"
    assert "plane" not in stimulus_from_spec(_spec().stimuli[0]).describe()


def test_a_sagittal_chain_refuses_the_frontal_plane_and_the_weight_shift() -> None:
    push = _spec(body={"chain": "humanoid"}, controller={})
    with pytest.raises(ParameterError, match=r"stimuli\[0\]\.plane"):
        run_experiment(push)
    shift = _spec(
        body={"chain": "humanoid"},
        controller={},
        stimuli=[{"protocol": "weight_shift", "offset_cm": 5.0}],
    )
    with pytest.raises(ParameterError, match=r"stimuli\[0\]\.protocol"):
        run_experiment(shift)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"controller": {"modules": {"elbow": {"kp_mgh": 1.0}}}}, "controller.modules.elbow"),
        (
            {
                "stimuli": [
                    {"protocol": "push", "amplitude_n": 10.0, "duration_ms": 100.0, "link": "arm"}
                ]
            },
            r"stimuli\[0\]\.link",
        ),
        (
            {
                "stimuli": [
                    {
                        "protocol": "push",
                        "amplitude_n": 10.0,
                        "duration_ms": 100.0,
                        "link": "pelvis",
                        "height_m": 0.5,
                    }
                ]
            },
            r"stimuli\[0\]\.height_m",
        ),
        (
            {
                "stimuli": [
                    {
                        "protocol": "voluntary_lean",
                        "joint": "neck",
                        "amplitude_deg": 1.0,
                        "duration_s": 1.0,
                    }
                ]
            },
            r"stimuli\[0\]\.joint",
        ),
        ({"vision": "open"}, "vision"),
        ({"controller": {"control_dt_s": 0.002}}, "controller.control_dt_s"),
    ],
)
def test_a_biped_spec_that_does_not_fit_is_refused_naming_the_field(
    changes: dict[str, Any], field: str
) -> None:
    with pytest.raises(ParameterError, match=field):
        check_biped_spec(_spec(**changes))


def test_weight_shift_record_round_trip_and_needs_the_body() -> None:
    shift = WeightShift(0.05, 2.0, start=0.5, hold=1.0, com_height=0.9)
    again = stimulus_from_record(shift.describe())
    assert isinstance(again, WeightShift) and again.describe() == shift.describe()
    with pytest.raises(ParameterError, match="com_height"):
        WeightShift(0.05, 2.0).angle()


def test_run_experiment_runs_the_biped_and_records_readable_metadata() -> None:
    fractions: list[float] = []
    trial = run_experiment(_spec(), progress=fractions.append)
    assert trial.outcome == "completed" and fractions[-1] == 1.0
    d = trial.data
    for col in ("pelvis_roll_space", "upper_pitch_space", "com_y", "cop_y", "load_l", "load_r"):
        assert col in d.columns
    assert d.com_y.min() < -0.001  # the push moved it to the right (-y)
    meta = trial.meta  # the typed reader (declab.metadata.TrialMetadata)
    assert meta.body is not None and meta.body.name == "biped"
    assert meta.controller is not None
    assert set(meta.controller.modules) == {
        "ankle",
        "knee",
        "hip",
        "ankle_roll",
        "lumbosacral_roll",
    }
    assert [s.kind for s in meta.stimuli] == ["push"]
    assert trial.metadata["biped"]["planes"] == ["frontal"]
    stored = meta.experiment_spec()
    assert stored.body.chain == "biped"
    assert isinstance(stored.stimuli[0], PushSpec) and stored.stimuli[0].plane == "frontal"


def test_a_biped_spec_posted_to_the_api_runs(tmp_path: Path) -> None:
    settings = Settings(
        data_root=tmp_path / "data", presets_dir=tmp_path / "presets", workers=1, auth="off"
    )
    (tmp_path / "presets").mkdir()
    with TestClient(create_app(settings)) as client:
        r = client.post("/api/runs", json=_spec().model_dump(mode="json"))
        assert r.status_code == 202, r.text
        job_id, run_id = r.json()["job_id"], r.json()["run_id"]
        job = wait_for_jobs(client, [job_id])[job_id]
        assert job["state"] == "done", job
        assert client.get(f"/api/runs/{run_id}").json()["outcome"] == "completed"
        traces = client.get(
            f"/api/runs/{run_id}/traces", params={"columns": "pelvis_roll_space,load_r,cop_y"}
        )
        assert traces.status_code == 200 and traces.json()["data"]["load_r"]
        bad = _spec(controller={"modules": {"elbow": {"kp_mgh": 1.0}}}).model_dump(mode="json")
        r = client.post("/api/runs", json=bad)
        assert r.status_code == 422 and "elbow" in r.text
