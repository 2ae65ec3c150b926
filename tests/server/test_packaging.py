"""Installed without the server extra, the server says which extra to install."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from .conftest import subprocess_env


def test_the_server_without_its_extra_names_the_extra() -> None:
    script = textwrap.dedent(
        """
        import sys
        class NoSettings:
            def find_spec(self, name, path=None, target=None):
                if name == "pydantic_settings":
                    raise ModuleNotFoundError("No module named 'pydantic_settings'", name=name)
        sys.meta_path.insert(0, NoSettings())
        import declab.server
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], env=subprocess_env(), capture_output=True, text=True
    )
    assert proc.returncode != 0
    assert "pip install 'declab[server]'" in proc.stderr, proc.stderr[-500:]
