"""Frames to and from a drive link, counted and logged: what the link backends share.

:class:`FrameIO` is a mixin for a :class:`hal.base.Hal` on a :class:`hal.transport.Transport`
(hal.bridge.BridgeHal for the rtctl protocol and ODrive, hal.cia402_bridge.Cia402Hal).
``_send`` puts one frame on the link; ``_poll`` hands every frame received to the backend's
``_handle(frame, rx_perf_ns)`` in arrival order. Both count in ``link_counters`` (``tx_frames``,
``send_errors``, ``rx_frames``) and write each frame to the run's ``frame_log`` (tick, t_ns on
the run's clock, FRAME_TX / FRAME_RX, arbitration id, data); a received frame's t_ns is its
arrival (the kernel's receive stamp where the transport has one), a sent frame's the time it
went out. A frame the log cannot hold is still handled.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from hal.base import FRAME_RX, FRAME_TX
from hal.protocols.rtctl_drive import Frame

if TYPE_CHECKING:
    from collections.abc import Callable

    from hal.base import Clock
    from hal.transport import Transport


class FrameIO:
    """Send and receive frames on ``self._tr`` (see the module docstring)."""

    _tr: Transport | None
    _clock: Clock | None
    _tick: int
    link_counters: dict[str, int]
    frame_log: Callable[[int, int, int, int, bytes], None] | None

    def _handle(self, f: Frame, rx_perf: int) -> None:
        """Take one received frame (``rx_perf``: its arrival, perf_counter_ns)."""
        raise NotImplementedError

    def _send(self, frame: Frame) -> bool:
        """Send ``frame``; False if the link is closed or the send failed (counted)."""
        tr = self._tr
        if tr is None:
            return False
        if tr.send([frame]) != 1:
            self.link_counters["send_errors"] += 1
            return False
        self.link_counters["tx_frames"] += 1
        log = self.frame_log
        if log is not None:
            t = self._clock.now_ns() if self._clock is not None else 0
            log(self._tick, t, FRAME_TX, frame.arbitration_id, frame.data)
        return True

    def _poll(self, timeout_s: float) -> None:
        """Handle what the link received, waiting up to ``timeout_s`` s for the first frame."""
        tr = self._tr
        if tr is None:
            return
        frames = tr.recv(timeout_s)
        if not frames:
            return
        stamps = tr.rx_ns  # each frame's arrival, perf_counter_ns
        self.link_counters["rx_frames"] += len(frames)
        log = self.frame_log
        if log is None:  # the per-tick case without a log: nothing else per frame
            handle = self._handle
            for i, f in enumerate(frames):
                handle(f, stamps[i])
            return
        clock = self._clock
        t = clock.now_ns() - time.perf_counter_ns() if clock is not None else 0
        for f, rx in zip(frames, stamps, strict=True):
            try:  # on the run's clock
                log(self._tick, t + rx, FRAME_RX, f.arbitration_id, f.data)
            except Exception:  # noqa: BLE001 - a frame the log cannot hold is still handled
                pass
            self._handle(f, rx)
