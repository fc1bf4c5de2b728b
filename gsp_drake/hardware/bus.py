"""The controller's end of the bus. Over UDP it is the ``lcm`` package's own LCM object: its
subscriptions queue what arrives between two reads (here up to ``QUEUE_CAPACITY`` messages),
where a Python subscription on Drake's ``DrakeLcm`` holds one and drops the rest (measured: 20
of 5000 statuses lost at 1 kHz on loopback). In-process (``memq://``) it is the station's own
``DrakeLcm``, since a memq bus is an object, not an address."""

import time
from collections.abc import Callable

import lcm
from pydrake.lcm import DrakeLcm

QUEUE_CAPACITY = 1000


class Bus:
    """``subscribe(channel, handler(bytes))``, ``publish(channel, bytes)`` and
    ``handle(timeout_ms)`` (delivers everything that has arrived, waiting up to
    ``timeout_ms`` for the first; returns how many) over ``url``, or over ``drake_lcm``."""

    def __init__(self, url: str | None = None, *, drake_lcm: DrakeLcm | None = None):
        if (url is None) == (drake_lcm is None):
            raise ValueError("give a bus URL or a DrakeLcm, not both or neither")
        self._drake = drake_lcm
        self._lcm = None if drake_lcm is not None else lcm.LCM(url)
        self._subscriptions = []
        self.url = url or drake_lcm.get_lcm_url()

    def subscribe(self, channel: str, handler: Callable[[bytes], None]):
        if self._drake is not None:
            self._drake.Subscribe(channel, handler)
            return
        subscription = self._lcm.subscribe(channel, lambda _, data: handler(data))
        subscription.set_queue_capacity(QUEUE_CAPACITY)
        self._subscriptions.append(subscription)

    def publish(self, channel: str, data: bytes):
        if self._drake is not None:
            self._drake.Publish(channel, data)
        else:
            self._lcm.publish(channel, data)

    def handle(self, timeout_ms: int = 0) -> int:
        if self._drake is not None:
            return self._drake.HandleSubscriptions(timeout_ms)
        handled = 0
        try:
            while self._lcm.handle_timeout(timeout_ms if not handled else 0) > 0:
                handled += 1
        except OSError as error:
            # A signal (Ctrl-C, SIGTERM) interrupts LCM's wait and it raises OSError before
            # Python's handler runs: let the handler run now (it raises KeyboardInterrupt,
            # which the programs handle: hold sent, files written); a real error stays one.
            time.sleep(0)
            raise OSError(f"the LCM bus {self.url} failed: {error}") from error
        return handled
