"""Both programs' end of the bus. Over UDP it is the ``lcm`` package's own LCM objects: their
subscriptions queue what arrives between two reads (here up to ``QUEUE_CAPACITY`` messages),
where a Python subscription on Drake's ``DrakeLcm`` holds one and drops the rest (measured: 20
of 5000 statuses lost at 1 kHz on loopback). In-process (``memq://``) it is the station's own
``DrakeLcm``, since a memq bus is an object, not an address.

Over ``udpm://GROUP:PORT`` each channel has a port of its own (``channel_url``): statuses on
PORT, commands on PORT + 1. A program's socket then receives only the channel it reads: the
station's receive thread never wakes for its own statuses nor the controller's for its own
commands, and a flood on the command channel never reaches the controller's socket.
"""

import select
import time
from collections.abc import Callable
from urllib.parse import urlsplit, urlunsplit

import lcm
from pydrake.lcm import DrakeLcm

QUEUE_CAPACITY = 1000
# Each channel's port above the bus URL's (a platform's driver uses the same).
CHANNEL_PORT_OFFSETS = {"GSP_STATUS": 0, "GSP_COMMAND": 1}


def channel_url(url: str, channel: str) -> str:
    """The URL that ``channel`` travels on over the bus ``url``: for ``udpm://G:P?q`` the
    group G at port P + the channel's offset (``CHANNEL_PORT_OFFSETS``); other URLs as
    they are. ValueError for a channel without a port."""
    if not url.startswith("udpm://"):
        return url
    if channel not in CHANNEL_PORT_OFFSETS:
        raise ValueError(f"channel {channel!r} has no port on the bus (one of "
                         f"{sorted(CHANNEL_PORT_OFFSETS)})")
    parts = urlsplit(url)
    port = (parts.port or 7667) + CHANNEL_PORT_OFFSETS[channel]
    return urlunsplit(parts._replace(netloc=f"{parts.hostname}:{port}"))


class Bus:
    """``subscribe(channel, handler(bytes))``, ``publish(channel, bytes)`` and
    ``handle(timeout_ms)`` (delivers everything that has arrived, waiting up to
    ``timeout_ms`` for the first; returns how many) over ``url``, or over ``drake_lcm``."""

    def __init__(self, url: str | None = None, *, drake_lcm: DrakeLcm | None = None) -> None:
        if url is not None and drake_lcm is None:
            self.url: str = url  # "" is LCM's default bus
        elif url is None and drake_lcm is not None:
            self.url = drake_lcm.get_lcm_url()
        else:
            raise ValueError("give a bus URL or a DrakeLcm, not both or neither")
        self._drake = drake_lcm
        self._lcms: dict[str, lcm.LCM] = {}  # one per channel URL (UDP)
        self._reading: list[lcm.LCM] = []  # those with a subscription
        self._subscriptions: list[lcm.LCMSubscription] = []

    def _lcm(self, channel: str) -> lcm.LCM:
        url = channel_url(self.url, channel)
        if url not in self._lcms:
            self._lcms[url] = lcm.LCM(url)
        return self._lcms[url]

    def subscribe(self, channel: str, handler: Callable[[bytes], None]) -> None:
        """Calls ``handler(data)`` with each message of ``channel`` that ``handle`` delivers."""
        if self._drake is not None:
            self._drake.Subscribe(channel, handler)
            return
        bus = self._lcm(channel)
        subscription = bus.subscribe(channel, lambda _, data: handler(data))
        subscription.set_queue_capacity(QUEUE_CAPACITY)
        self._subscriptions.append(subscription)
        if bus not in self._reading:
            self._reading.append(bus)

    def publish(self, channel: str, data: bytes) -> None:
        """Sends ``data`` on ``channel``."""
        if self._drake is not None:
            self._drake.Publish(channel, data)
        else:
            self._lcm(channel).publish(channel, data)

    def handle(self, timeout_ms: int = 0) -> int:
        """Delivers every message that has arrived, waiting up to ``timeout_ms`` for the
        first; returns how many."""
        if self._drake is not None:
            return self._drake.HandleSubscriptions(timeout_ms)
        handled = 0
        try:
            if len(self._reading) == 1:
                bus = self._reading[0]
                while bus.handle_timeout(timeout_ms if not handled else 0) > 0:
                    handled += 1
                return handled
            if timeout_ms > 0 and self._reading:
                select.select(self._reading, [], [], timeout_ms / 1000)
            for bus in self._reading:
                while bus.handle_timeout(0) > 0:
                    handled += 1
        except OSError as error:
            # A signal (Ctrl-C, SIGTERM) interrupts LCM's wait and it raises OSError before
            # Python's handler runs: let the handler run now (it raises KeyboardInterrupt,
            # which the programs handle: hold sent, files written); a real error stays one.
            time.sleep(0)
            raise OSError(f"the LCM bus {self.url} failed: {error}") from error
        return handled
