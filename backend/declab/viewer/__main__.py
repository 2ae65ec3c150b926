"""``python -m declab.viewer --api http://127.0.0.1:8000 --port 8001``: run the 3D viewer alone.

The control endpoint (for the dashboard) listens on ``--control-port``
(default: the viewer port + 1). Stop with Ctrl-C.
"""

from __future__ import annotations

import argparse
import threading
from collections.abc import Sequence

from declab.viewer.app import start_viewer


def main(argv: Sequence[str] | None = None) -> None:
    """Parse the arguments, start the viewer and wait until interrupted."""
    parser = argparse.ArgumentParser(prog="python -m declab.viewer", description=__doc__)
    parser.add_argument("--api", default="http://127.0.0.1:8000", help="the lab server")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8001)
    parser.add_argument("--control-port", type=int)
    parser.add_argument("--api-key", help="when the lab server requires one")
    args = parser.parse_args(argv)
    handle = start_viewer(
        args.port, args.api, host=args.host, control_port=args.control_port, api_key=args.api_key
    )
    print(f"DEC Lab 3D viewer: {handle.url} (control: {handle.control_url}/state)")
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        handle.stop()


if __name__ == "__main__":
    main()
