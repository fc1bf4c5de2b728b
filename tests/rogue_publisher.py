"""A rogue process on the platform's bus, for the network-namespace tests: publishes one kind
of message at a rate for a while, then stops (``python -m tests.rogue_publisher --help``).
Kinds: ``garbage`` (command-sized bytes of another type), ``commands`` (valid-looking
unsigned commands, 200 N on every leg, answering the newest status it saw with its session),
``stop-commands`` (``MODE_STOP`` alike), ``stop-statuses`` (statuses with
``FAULT_STOPPING``, one sequence ahead of the newest it saw, legs at 1.40 m)."""

import argparse
import time

from gsp_drake.hardware.bus import Bus
from gsp_drake.hardware.messages import (
    COMMAND_CHANNEL,
    COMMAND_SIZE,
    MODE_RUN,
    MODE_STOP,
    STATUS_CHANNEL,
    decode_status,
    encode_command,
    encode_status,
    utime_of,
)
from gsp_drake.lcmtypes import lcmt_gsp_status


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--url", required=True)
    parser.add_argument("--kind", required=True,
                        choices=("garbage", "commands", "stop-commands", "stop-statuses"))
    parser.add_argument("--rate", type=float, required=True, help="messages per second")
    parser.add_argument("--duration", type=float, required=True, help="seconds")
    parser.add_argument("--delay", type=float, default=0.0, help="seconds before it starts")
    args = parser.parse_args()
    bus = Bus(args.url)  # each channel on its own port, as the programs'

    newest = {"status": None}

    def on_status(data):
        status, _why = decode_status(data)  # no key: reads what anyone on the host can
        if status is not None and (newest["status"] is None or
                                   status.sequence > newest["status"].sequence):
            newest["status"] = status

    bus.subscribe(STATUS_CHANNEL, on_status)
    time.sleep(args.delay)
    period = 1.0 / args.rate
    start = time.perf_counter()
    sent = 0
    while time.perf_counter() - start < args.duration:
        bus.handle(0)
        status = newest["status"]
        k = status.sequence if status is not None else 0
        session = status.session if status is not None else 0
        if args.kind == "garbage":
            bus.publish(COMMAND_CHANNEL, bytes([sent % 251]) * COMMAND_SIZE)
        elif args.kind in ("commands", "stop-commands"):
            mode = MODE_RUN if args.kind == "commands" else MODE_STOP
            bus.publish(COMMAND_CHANNEL, encode_command(
                utime=utime_of(k, 1e-3), status_sequence=k, leg_forces=[200.0] * 6,
                mode=mode, session=session, controller_id=0x0BAD))
        else:
            bus.publish(STATUS_CHANNEL, encode_status(
                utime=utime_of(k + 1, 1e-3), sequence=k + 1, session=session,
                leg_lengths=[1.40] * 6, leg_velocities=[0.0] * 6, drive_currents=[0.0] * 6,
                fault_bits=lcmt_gsp_status.FAULT_STOPPING, cycle_count=k + 1))
        sent += 1
        left = start + sent * period - time.perf_counter()
        if left > 0.001:  # sleeps in bursts of a millisecond or so: it takes no whole CPU
            time.sleep(left)
    print(f"rogue: sent {sent} {args.kind} messages", flush=True)


if __name__ == "__main__":
    main()
