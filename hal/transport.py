"""Transports for firmware_sim: the same Frames over python-can or a serial byte stream.

A transport moves :class:`hal.protocol.Frame` objects and nothing else; the Drive never sees
python-can or pyserial. Lifecycle after python-can's BusABC: the constructor validates and
opens (raising :class:`rtctl.errors.HalInitError` ``from`` the driver's error, and a transport
whose constructor failed is never open); ``close()`` is safe to call twice; transports are
context managers. In the per-tick path ``recv()`` and ``send()`` never raise: driver errors are
counted in ``stats`` and the tick goes on (the host's watchdog and the drive's see the gap).

CAN via python-can: any interface name python-can knows (``socketcan`` on a real rig,
``virtual`` in one process, ``udp_multicast`` between processes). For ``udp_multicast`` the
channel must be an IPv6 *interface-local* group ``ff11:…`` and the hop limit is fixed at 0, so
the traffic never leaves the machine; python-can's default group (``ff15:…``, site-local) and
IPv4 groups are refused. Extended, remote and error frames are dropped and counted.

Serial via pyserial (a device, a pty path, or a pyserial URL such as ``loop://``): frames are
COBS-framed by :mod:`hal.framing`; the port is opened non-blocking (``timeout=0``).
"""

from __future__ import annotations

import ipaddress
from abc import ABC, abstractmethod
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from hal.framing import FrameDecoder, encode_frame
from hal.protocol import Frame
from rtctl.errors import ConfigError, HalInitError

MAX_RECV_PER_CALL = 256  # frames drained per recv() call (bounds the time spent in one tick)


@dataclass(slots=True)
class TransportStats:
    """Counts kept by a transport (frames, not bytes)."""

    sent: int = 0
    received: int = 0
    send_errors: int = 0
    recv_errors: int = 0
    dropped: int = 0  # received but not a classic data frame (extended, remote, error, FD)


class Transport(ABC):
    """Moves Frames. ``recv()`` returns what has arrived (non-blocking); ``send()`` writes."""

    def __init__(self) -> None:
        self.stats = TransportStats()
        self._open = False

    @property
    def is_open(self) -> bool:
        return self._open

    def recv(self) -> list[Frame]:
        """Frames received since the last call, oldest first. Never raises."""
        if not self._open:
            return []
        try:
            frames = self._recv()
        except Exception:  # noqa: BLE001 - the tick path must not raise; counted
            self.stats.recv_errors += 1
            return []
        self.stats.received += len(frames)
        return frames

    def send(self, frames: list[Frame]) -> int:
        """Send ``frames`` in order; returns how many went out. Never raises."""
        if not self._open or not frames:
            return 0
        try:
            n = self._send(frames)
        except Exception:  # noqa: BLE001 - counted, the tick goes on
            self.stats.send_errors += 1
            return 0
        self.stats.sent += n
        self.stats.send_errors += len(frames) - n
        return n

    def close(self) -> None:
        """Release the device. Safe to call twice."""
        if self._open:
            self._open = False
            self._close()

    def __enter__(self) -> Transport:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @abstractmethod
    def _recv(self) -> list[Frame]: ...

    @abstractmethod
    def _send(self, frames: list[Frame]) -> int: ...

    @abstractmethod
    def _close(self) -> None: ...


def check_multicast_group(channel: str) -> str:
    """``channel`` if it is an IPv6 interface-local multicast group ff11:…, else ConfigError."""
    try:
        addr = ipaddress.IPv6Address(channel.split("%")[0])
    except ValueError as err:
        raise ConfigError(
            "transport.channel", channel, "an IPv6 interface-local multicast group ff11:…"
        ) from err
    if addr.packed[0] != 0xFF or addr.packed[1] != 0x11:
        raise ConfigError(
            "transport.channel",
            channel,
            "an IPv6 interface-local multicast group ff11:… (never ff15:… or IPv4 here)",
        )
    return channel


class CanTransport(Transport):
    """Classic CAN frames through a python-can Bus."""

    def __init__(
        self,
        interface: str,
        channel: str,
        *,
        bitrate: int | None = None,
        port: int = 43113,
        **kwargs: Any,
    ) -> None:
        super().__init__()
        opts: dict[str, Any] = dict(kwargs)
        if interface == "udp_multicast":
            check_multicast_group(channel)
            opts.update(port=port, hop_limit=0, fd=False)
        elif bitrate is not None:
            opts["bitrate"] = bitrate
        try:
            import can
        except ImportError as err:
            raise HalInitError("python-can is not installed") from err
        self._can = can
        try:
            self._bus = can.Bus(interface=interface, channel=channel, **opts)
        except Exception as err:
            raise HalInitError(
                f"cannot open CAN interface {interface!r} {channel!r}: {err}"
            ) from err
        self._open = True

    def _recv(self) -> list[Frame]:
        out: list[Frame] = []
        bus = self._bus
        for _ in range(MAX_RECV_PER_CALL):
            msg = bus.recv(timeout=0.0)
            if msg is None:
                break
            if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd:
                self.stats.dropped += 1
                continue
            out.append(Frame(msg.arbitration_id, bytes(msg.data)))
        return out

    def _send(self, frames: list[Frame]) -> int:
        n = 0
        msg_cls = self._can.Message
        for f in frames:
            try:
                self._bus.send(
                    msg_cls(arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False)
                )
                n += 1
            except self._can.CanError:
                pass
        return n

    def _close(self) -> None:
        self._bus.shutdown()


class SerialTransport(Transport):
    """COBS-framed frames over a pyserial port (device path, pty path or pyserial URL)."""

    def __init__(self, port: str, *, baudrate: int = 921_600) -> None:
        super().__init__()
        try:
            import serial
        except ImportError as err:
            raise HalInitError("pyserial is not installed") from err
        self._serial_mod = serial
        try:
            self._port = serial.serial_for_url(port, baudrate=baudrate, timeout=0, write_timeout=0)
        except Exception as err:
            raise HalInitError(f"cannot open serial port {port!r}: {err}") from err
        self.decoder = FrameDecoder()
        self._open = True

    def _recv(self) -> list[Frame]:
        n = self._port.in_waiting
        if not n:
            return []
        return self.decoder.feed(self._port.read(n))

    def _send(self, frames: list[Frame]) -> int:
        data = b"".join(encode_frame(f) for f in frames)
        try:
            written = self._port.write(data)
        except self._serial_mod.SerialTimeoutException:
            return 0  # output buffer full: the frames are lost, counted by the caller
        return len(frames) if written is None or written == len(data) else 0

    def _close(self) -> None:
        self._port.close()


def open_transport(kind: str, **options: Any) -> Transport:
    """Open a transport by name: ``"can"`` (interface, channel, ...) or ``"serial"`` (port, ...)."""
    if kind == "can":
        return CanTransport(**options)
    if kind == "serial":
        return SerialTransport(**options)
    raise ConfigError("transport", kind, "one of 'can', 'serial'")
