"""Non-blocking run recording: shared-memory ring → writer process → MCAP, and log reading.

- :mod:`rtctl.recorder.ring`: the single-producer single-consumer record ring the loop pushes to.
- :mod:`rtctl.recorder.writer`: the spawned process that drains the ring into an MCAP file.
- :mod:`rtctl.recorder.reader`: :func:`read_log`, :func:`log_info`, :func:`recover`.
"""
