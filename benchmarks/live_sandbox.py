"""The live sandbox against wall-clock time: two sessions on a real server.

Starts ``python -m declab.server`` (no workers, no viewer), opens two live
sessions of the four-link humanoid under a slow support tilt, watches both
sockets for ``--seconds`` (default 60) and reports per session the frames
delivered per second, simulated over wall time, and the wall time from a gain
sent over the socket to the first frame that reflects it (median of 10).

    .venv/bin/python benchmarks/live_sandbox.py              # 60 s
    .venv/bin/python benchmarks/live_sandbox.py --seconds 10
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import websockets

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from serverproc import child_env, free_port  # noqa: E402

SPEC: dict[str, Any] = {
    "name": "live-benchmark",
    "duration_s": 60.0,
    "body": {"chain": "humanoid"},
    "stimuli": [{"protocol": "support_tilt_sine", "amplitude_deg": 2.0, "frequency_hz": 0.1}],
}


async def watch(url: str, seconds: float) -> dict[str, float]:
    """Frames/s and simulated/wall over ``seconds``; then 10 gain round trips."""
    async with websockets.connect(url) as ws:
        frames: list[tuple[float, float]] = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = json.loads(await ws.recv())
            if msg["type"] == "frame":
                frames.append((time.monotonic(), msg["time"]))
        frames = frames[10:]
        wall = frames[-1][0] - frames[0][0]
        sim = frames[-1][1] - frames[0][1]
        delays = []
        for i in range(10):
            sent = time.monotonic()
            await ws.send(json.dumps({"set": {"controller.modules.ankle.kp_mgh": 1.0 + 0.01 * i}}))
            target = None
            while True:
                msg = json.loads(await ws.recv())
                if msg["type"] == "ack":
                    target = msg["applied"]
                if msg["type"] == "frame" and target is not None and msg["applied"] >= target:
                    delays.append(time.monotonic() - sent)
                    break
        return {
            "fps": len(frames) / wall,
            "pace": sim / wall,
            "gain_ms": 1e3 * statistics.median(delays),
            "gain_max_ms": 1e3 * max(delays),
        }


async def run(port: int, seconds: float) -> list[dict[str, float]]:
    async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}") as client:
        ids = [(await client.post("/api/live", json=SPEC)).json()["session_id"] for _ in range(2)]
        results = await asyncio.gather(
            *(watch(f"ws://127.0.0.1:{port}/api/live/{sid}", seconds) for sid in ids)
        )
        for sid in ids:
            await client.post(f"/api/live/{sid}/stop")
    return list(results)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        cmd = [sys.executable, "-m", "declab.server", "--port", str(port), "--data", tmp]
        cmd += ["--workers", "0", "--no-viewer", "--auth", "off"]
        log = open(Path(tmp) / "server.log", "wb")  # noqa: SIM115
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=child_env())
        try:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                try:
                    if httpx.get(f"http://127.0.0.1:{port}/api/health").json()["ready"]:
                        break
                except (httpx.HTTPError, KeyError):
                    pass
                time.sleep(0.1)
            results = asyncio.run(run(port, args.seconds))
        finally:
            proc.terminate()
            proc.wait(timeout=30)
            log.close()
    print(f"two live sessions, {args.seconds:.0f} s each, loopback")
    for i, r in enumerate(results):
        print(
            f"session {i + 1}: {r['fps']:.1f} frames/s, simulated/wall {r['pace']:.4f}, "
            f"gain set -> frame {r['gain_ms']:.1f} ms (max {r['gain_max_ms']:.1f} ms)"
        )


if __name__ == "__main__":
    main()
