"""Replays: a stored run as a sequence of MuJoCo ``qpos``, read through the REST API.

A run's traces hold the platform pose (``support_translation``,
``support_tilt``) and every joint angle (``<joint>_angle``): exactly the
model's ``qpos`` (support slide, support hinge, then one hinge per link, see
:mod:`declab.body.model`). The model itself is rebuilt from the run's spec
(the same anthropometric chain the worker simulated). Nothing is simulated.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import httpx
import mujoco
import numpy as np
from numpy.typing import NDArray

from declab.body.model import BodyModel, build_model
from declab.experiment import build_body
from declab.spec import ExperimentSpec, PushSpec

__all__ = ["MAX_REPLAY_POINTS", "Replay", "RunApi", "pose_qpos", "qpos_columns"]

FloatArray = NDArray[np.float64]

#: Samples fetched for a replay (60 s at 1 kHz is decimated to 100 Hz).
MAX_REPLAY_POINTS = 6_000


def qpos_columns(body: BodyModel) -> list[str]:
    """Trace columns that fill ``qpos``, in ``qpos`` order."""
    columns = [""] * body.model.nq
    columns[int(body.support_qpos[0])] = "support_translation"
    columns[int(body.support_qpos[1])] = "support_tilt"
    for adr, joint in zip(body.qpos_adr, body.chain.joint_names, strict=True):
        columns[int(adr)] = f"{joint}_angle"
    if "" in columns:
        raise ValueError("the model has qpos entries no trace column fills")
    return columns


def pose_qpos(body: BodyModel, pose: Mapping[str, float]) -> FloatArray:
    """``qpos`` of a live pose snapshot (``support_translation``, ``support_tilt``,
    ``<joint>_angle``; see ``declab.simulate``), in the model's ``qpos`` order.

    Raises:
        ValueError: A value the model needs is missing or not finite.
    """
    columns = qpos_columns(body)
    missing = [c for c in columns if c not in pose]
    if missing:
        raise ValueError(f"the pose lacks {missing}")
    qpos = np.array([float(pose[c]) for c in columns], dtype=float)
    if not np.isfinite(qpos).all():
        raise ValueError("the pose has non-finite values")
    return qpos


@dataclass
class Replay:
    """One run, ready to draw: its model, times and ``qpos`` per sample.

    Attributes:
        run_id: The run.
        spec: The spec it was simulated with.
        body: The compiled model of its body.
        time: Sample times, s, shape (T,).
        qpos: Shape (T, nq).
        push_force: Total push force per sample, N, shape (T,) (zeros without a push).
        outcome: ``completed``, ``fell`` or ``unstable``.
    """

    run_id: str
    spec: ExperimentSpec
    body: BodyModel
    time: FloatArray
    qpos: FloatArray
    push_force: FloatArray
    outcome: str = "completed"
    extra: dict[str, FloatArray] = field(default_factory=dict)

    @classmethod
    def from_traces(
        cls,
        run_id: str,
        spec: ExperimentSpec | Mapping[str, Any],
        traces: Mapping[str, Sequence[float | None]],
        outcome: str = "completed",
    ) -> Replay:
        """From a spec and trace columns (``GET /api/runs/{id}/traces`` ``data``)."""
        spec = spec if isinstance(spec, ExperimentSpec) else ExperimentSpec.model_validate(spec)
        body = build_model(build_body(spec.body), spec.dt_s)
        columns = qpos_columns(body)
        time = _column(traces, "time")
        qpos = np.column_stack([_column(traces, c) for c in columns])
        finite = np.isfinite(qpos).all(axis=1) & np.isfinite(time)
        push = _column(traces, "push_force") if "push_force" in traces else np.zeros_like(time)
        push = np.nan_to_num(push)
        return cls(run_id, spec, body, time[finite], qpos[finite], push[finite], outcome)

    @property
    def duration(self) -> float:
        """Last sample time, s (0 for an empty run)."""
        return float(self.time[-1]) if self.time.size else 0.0

    @property
    def push(self) -> PushSpec | None:
        """The run's first push stimulus, if any (where the arrow is drawn)."""
        for s in self.spec.stimuli:
            if isinstance(s, PushSpec):
                return s
        return None

    def index_at(self, t: float) -> int:
        """The last sample at or before ``t`` (clamped to the run)."""
        if not self.time.size:
            return 0
        return max(0, min(len(self.time) - 1, bisect_right(self.time.tolist(), t) - 1))

    def qpos_at(self, t: float) -> FloatArray:
        """``qpos`` at time ``t``, linearly interpolated between samples (s)."""
        if self.time.size < 2:
            return np.array(self.qpos[0] if self.time.size else self.body.model.qpos0)
        t = min(max(t, float(self.time[0])), float(self.time[-1]))
        i = min(self.index_at(t), len(self.time) - 2)
        t0, t1 = float(self.time[i]), float(self.time[i + 1])
        w = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        return np.asarray((1 - w) * self.qpos[i] + w * self.qpos[i + 1], dtype=float)

    def push_at(self, t: float) -> float:
        """Push force at time ``t`` (the sample at or before it), N."""
        return float(self.push_force[self.index_at(t)]) if self.time.size else 0.0


def _column(traces: Mapping[str, Sequence[float | None]], name: str) -> FloatArray:
    if name not in traces:
        raise KeyError(f"the run has no column {name!r}")
    return np.array([np.nan if v is None else v for v in traces[name]], dtype=float)


class RunApi:
    """The few REST calls the viewer makes (``api_base_url``: e.g. ``http://127.0.0.1:8000``).

    Every call may carry the key of the user it is made for (``key``): the
    dashboard sends its user's key with each control request, and the viewer
    reads runs with it, so the lab's own rules decide what that user may see.
    Without one, ``api_key`` (the viewer's own, if it was started with one) is
    sent. Keys travel in the ``Authorization`` header only, never in a URL.

    Args:
        api_base_url: The lab server.
        api_key: The viewer's own API key, if the server requires one.
        timeout_s: Per-request timeout.
    """

    def __init__(self, api_base_url: str, api_key: str | None = None, timeout_s: float = 30.0):
        self.api_key = api_key or None
        self.client = httpx.Client(base_url=api_base_url.rstrip("/"), timeout=timeout_s)

    def close(self) -> None:
        """Close the HTTP connection pool."""
        self.client.close()

    def _headers(self, key: str | None) -> dict[str, str]:
        token = key or self.api_key
        return {"Authorization": f"Bearer {token}"} if token else {}

    def get(self, path: str, *, key: str | None = None, **params: Any) -> Any:
        """GET ``path`` (as the user of ``key``) and decode JSON; raises
        ``httpx.HTTPStatusError`` on 4xx/5xx."""
        response = self.client.get(path, params=params or None, headers=self._headers(key))
        response.raise_for_status()
        return response.json()

    def post(self, path: str, body: Any, *, key: str | None = None) -> Any:
        """POST JSON ``body`` to ``path``; the answer as JSON (errors raise)."""
        response = self.client.post(path, json=body, headers=self._headers(key))
        if response.status_code == 422:
            raise ValueError(_first_error(response.json()))
        response.raise_for_status()
        return response.json()

    def status_of(self, path: str, *, key: str | None = None) -> int:
        """The HTTP status ``GET path`` answers (as the user of ``key``); 0 if unreachable."""
        try:
            return self.client.get(path, headers=self._headers(key)).status_code
        except httpx.HTTPError:
            return 0

    def load_replay(
        self, run_id: str, max_points: int = MAX_REPLAY_POINTS, *, key: str | None = None
    ) -> Replay:
        """Fetch a run's spec and the columns a replay needs (as the user of
        ``key``), and build the :class:`Replay`."""
        record = self.get(f"/api/runs/{run_id}", key=key)
        spec = ExperimentSpec.model_validate(self.get(f"/api/runs/{run_id}/spec", key=key))
        body = build_model(build_body(spec.body), spec.dt_s)
        columns = ["time", *qpos_columns(body)]
        if any(isinstance(s, PushSpec) for s in spec.stimuli):
            columns.append("push_force")
        traces = self.get(
            f"/api/runs/{run_id}/traces", key=key, columns=",".join(columns), max_points=max_points
        )
        return Replay.from_traces(run_id, spec, traces["data"], record.get("outcome", "completed"))

    def recent_runs(self, limit: int = 50) -> list[dict[str, Any]]:
        """The newest runs in the catalog."""
        items: list[dict[str, Any]] = self.get("/api/runs", limit=limit)["items"]
        return items


def _first_error(payload: Any) -> str:
    detail = payload.get("detail") if isinstance(payload, dict) else payload
    if isinstance(detail, list) and detail:
        first = detail[0]
        loc = ".".join(str(p) for p in first.get("loc", []) if p != "body")
        return f"{loc}: {first.get('msg', 'invalid')}"
    return str(detail)


def model_poses(body: BodyModel, qpos: FloatArray) -> dict[str, tuple[FloatArray, FloatArray]]:
    """``{body name: (position, wxyz)}`` from MuJoCo itself (for checks and tests)."""
    data = mujoco.MjData(body.model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(body.model, data)
    return {
        body.model.body(b).name: (np.array(data.xpos[b]), np.array(data.xquat[b]))
        for b in range(1, body.model.nbody)
    }
