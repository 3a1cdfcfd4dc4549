"""scservo_sdk's PortHandler with what the SDK leaves out.

- exclusive open (a second process gets PortBusy instead of silently sharing the bus);
- `clearPort()` really drops stale input (the SDK's version only drains TX, so after a timeout the next
  transaction reads the previous, late reply as its own);
- reads block in select() until bytes or the deadline arrive, instead of busy-waiting on a timeout-0 read;
- a monotonic clock and a configurable packet timeout (LeRobot's patch: tx time of the packet + 3 bytes +
  `timeout_ms`, default 50 ms, instead of the SDK's 34 ms that slow adapters miss);
- serial failures become PortLost / PortBusy.
"""

from __future__ import annotations

import errno
import select
import termios
import time

import scservo_sdk as scs
import serial

from chaoperform.buses.base import PortBusy, PortLost

DEFAULT_TIMEOUT_MS = 50.0


class CheckedPortHandler(scs.PortHandler):
    def __init__(self, port_name: str, timeout_ms: float = DEFAULT_TIMEOUT_MS) -> None:
        super().__init__(port_name)
        self.timeout_ms = timeout_ms

    def setupPort(self, cflag_baud: int) -> bool:  # noqa: N802 (SDK name)
        if self.is_open:
            self.closePort()
        try:
            self.ser = serial.Serial(port=self.port_name, baudrate=self.baudrate, bytesize=serial.EIGHTBITS,
                                     timeout=0, exclusive=True)
        except serial.SerialException as err:
            if err.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EBUSY):
                raise PortBusy(f"{self.port_name} is opened by another program (close it first)") from err
            raise PortLost(f"cannot open {self.port_name}: {err}") from err
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def closePort(self) -> None:  # noqa: N802
        if self.ser is not None:
            self.ser.close()
        self.is_open = False

    def clearPort(self) -> None:  # noqa: N802
        self._guard(self.ser.reset_input_buffer)

    def readPort(self, length: int) -> bytes:  # noqa: N802
        def read() -> bytes:
            if not self.ser.in_waiting:
                remaining_ms = self.packet_timeout - self.getTimeSinceStart()
                if remaining_ms > 0:
                    select.select([self.ser.fileno()], [], [], remaining_ms / 1000.0)
            return self.ser.read(length)

        return self._guard(read)

    def writePort(self, packet: list[int] | bytes) -> int:  # noqa: N802
        return self._guard(lambda: self.ser.write(bytes(packet)))

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * (packet_length + 3) + self.timeout_ms

    def getCurrentTime(self) -> float:  # noqa: N802
        return time.monotonic() * 1000.0

    def drain(self, quiet_s: float, limit_s: float = 1.0) -> None:
        """Drop input until the line has been quiet for `quiet_s` (at most `limit_s`): late replies."""
        end = time.monotonic() + limit_s
        while True:
            self.clearPort()
            ready = self._guard(lambda: select.select([self.ser.fileno()], [], [], quiet_s)[0])
            if not ready or time.monotonic() > end:
                return
            time.sleep(0.001)  # let the rest of a packet arrive before dropping it

    def _guard(self, action):
        if self.ser is None or not self.ser.is_open:
            raise PortLost(f"{self.port_name} is closed")
        try:
            return action()
        except (serial.SerialException, OSError, termios.error) as err:
            raise PortLost(f"{self.port_name} was lost: {err}") from err
