"""The live sandbox: real-time trials stepped in the server process
(:mod:`~declab.server.live.engine`: one trial advanced on demand;
:mod:`~declab.server.live.sessions`: pacing, commands, idle timeout)."""
