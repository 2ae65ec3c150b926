"""``python -m declab.server``: run the lab server."""

from declab.server.main import main

if __name__ == "__main__":
    main()
