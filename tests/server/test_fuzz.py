"""Schema-based fuzzing of the whole API (schemathesis against /openapi.json):
no input may cause a server error, and answers match their declared schemas.

The schema is loaded when this module is imported (schemathesis' lazy fixture
loader does not support this pytest version), so the app's data root is a
temporary directory made here and removed when the test process exits.
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path
from typing import Any

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import response_schema_conformance

from declab.server import create_app
from declab.server.settings import Settings

PRESET = 'duration_s = 1.0\n[[stimuli]]\nprotocol = "push"\namplitude_n = 50\nduration_ms = 100\n'

_ROOT = Path(tempfile.mkdtemp(prefix="declab-fuzz-"))
atexit.register(shutil.rmtree, _ROOT, ignore_errors=True)  # also after --collect-only
(_ROOT / "presets").mkdir()
(_ROOT / "presets" / "push.toml").write_text(PRESET)
# No workers: fuzzed runs are validated and queued, never simulated.
_APP = create_app(
    Settings(
        data_root=_ROOT / "data",
        presets_dir=_ROOT / "presets",
        workers=0,
        auth="off",
        max_request_bytes=200_000,
    )
)
schema = schemathesis.openapi.from_asgi("/openapi.json", _APP)


@schema.parametrize()
@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    database=None,
    derandomize=True,
)
def test_api_never_fails_with_a_server_error(case: Any) -> None:
    case.call_and_validate(checks=[not_a_server_error, response_schema_conformance])
