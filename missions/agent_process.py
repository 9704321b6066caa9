"""``fieldsim agent``: one robot's autonomy in its own process, served over zenoh.

It loads the scenario itself (the keys stay in files; nothing secret crosses the wire),
checks that it is the simulator's (a fingerprint in the hello), builds a real
:class:`~autonomy.agent.RobotAgent` over a :class:`~missions.remote.BufferTransport` with the
counters the simulator kept for it, and answers port requests until the simulator says
``exit``, the simulator's session goes away, or its parent process (when spawned) dies.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import queue
import signal
import sys
import threading
import time

import numpy as np

from missions.remote import (
    SIM_ALIVE,
    AgentServer,
    BufferTransport,
    RemoteError,
    alive_key,
    body_id,
    check_endpoint,
    first_payload,
    hello_key,
    import_zenoh,
    port_key,
    port_keyring,
    restore_counters,
    scenario_fingerprint,
    zenoh_config,
)


def add_parser(sub) -> None:
    """Register ``fieldsim agent`` on the CLI's subparsers."""
    a = sub.add_parser("agent", help="run one robot's autonomy in this process, over zenoh "
                                     "(started by `run --transport zenoh`, or by hand)")
    a.add_argument("--robot", required=True, help="the robot's name in the scenario's team")
    a.add_argument("--connect", required=True, metavar="ENDPOINT",
                   help="the simulator's zenoh endpoint, e.g. tcp/127.0.0.1:7447")
    a.add_argument("--scenario", default="esric",
                   help="the simulator's scenario: a shipped name or a file (default esric)")
    a.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario overrides, as given to the simulator")
    from missions.commands import _seed

    a.add_argument("--seed", type=_seed, help="scenario seed override, as given to the simulator")
    a.add_argument("--wait", type=float, default=120.0,
                   help="seconds to wait for the simulator to answer the hello")
    a.add_argument("--parent-pid", type=int, help=argparse.SUPPRESS)
    a.set_defaults(fn=cmd_agent)


def cmd_agent(args: argparse.Namespace) -> int:
    from missions.cli import UserError
    from missions.commands import _load

    zenoh = import_zenoh()
    endpoint = check_endpoint(args.connect)
    scn = _load(args.scenario, args.set, args.seed)
    names = [r.name for r in scn.team]
    if args.robot not in names:
        raise UserError(f"--robot: {args.robot!r} is not in the team; expected one of {names}")
    if args.parent_pid is not None:
        # Spawned by a run: Ctrl-C in the terminal is the run's to handle (it ends us with
        # an exit request, or SIGTERM); we also end when the run's process is gone.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return _serve(zenoh, scn, args.robot, endpoint, args.wait, args.parent_pid)
    except KeyboardInterrupt:
        return 130


def _open(zenoh, endpoint: str, deadline: float):
    while True:
        try:
            return zenoh.open(zenoh_config(zenoh, connect=endpoint))
        except Exception as exc:  # zenoh.ZError: nothing listens there yet
            if time.monotonic() > deadline:
                from missions.cli import UserError

                why = str(exc).split(" at /")[0].strip().rstrip("!")  # not zenoh's source path
                raise UserError(f"agent: cannot reach the simulator at {endpoint}: {why}") from None
            time.sleep(0.2)


def _serve(zenoh, scn, robot: str, endpoint: str, wait_s: float, parent: int | None) -> int:
    from autonomy.agent import RobotAgent
    from autonomy.codec import Codec
    from autonomy.network import MC
    from missions import build
    from missions.cli import UserError
    from robots.registry import capabilities

    ids = [r.name for r in scn.team] + [MC]
    keyring = build.keyring(scn, ids, own=robot)  # its own private creation key only
    deadline = time.monotonic() + wait_s
    session = _open(zenoh, endpoint, deadline)
    requests: queue.Queue = queue.Queue()
    stop = threading.Event()

    def on_sim(sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            stop.set()  # the simulator's session ended

    held = []
    try:
        held.append(session.declare_queryable(port_key(robot), requests.put))
        held.append(session.liveliness().declare_subscriber(SIM_ALIVE, on_sim))
        held.append(session.liveliness().declare_token(alive_key(robot)))
        codec = Codec(robot, port_keyring(keyring, robot))
        hello = codec.encode_port({"robot": robot, "fingerprint": scenario_fingerprint(scn),
                                   "pid": os.getpid()})
        setup = None
        while setup is None:
            try:
                data = first_payload(session.get(hello_key(robot), payload=hello, timeout=10.0))
            except RemoteError as exc:
                raise UserError(f"agent {robot}: {exc}") from None
            if data is not None:
                msg = codec.decode(data)
                if msg.sender == body_id(robot) and isinstance(msg.payload, dict):
                    setup = msg.payload
                    break
            if time.monotonic() > deadline or _orphaned(parent):
                raise UserError(f"agent {robot}: no simulator answered at {endpoint}")
            time.sleep(0.2)
        world = build.build_world(scn)
        arena = np.asarray(scn.arena, float) if scn.arena else world.arena_polygon()
        base = tuple(scn.base) if scn.base else world.base
        entry = next(r for r in scn.team if r.name == robot)
        acfg = build.agent_config(scn, entry, capabilities(entry.kind), planner=setup["planner"],
                                  world=world, arena=arena, base=base,
                                  explore_only=bool(setup["explore_only"]))
        transport = BufferTransport(robot)
        agent = RobotAgent(acfg, transport, keyring, set(ids), None)
        restore_counters(agent, setup.get("nvm") or {})
        server = AgentServer(robot, agent, transport, keyring)
        while not server.done:
            try:
                query = requests.get(timeout=0.5)
            except queue.Empty:
                if stop.is_set() or _orphaned(parent):
                    break
                continue
            try:
                out = server.handle(query.payload.to_bytes() if query.payload is not None else b"")
                query.reply(port_key(robot), out)
            finally:
                query.drop()
        return 0
    finally:
        for obj in reversed(held):
            with contextlib.suppress(Exception):
                obj.undeclare()
        with contextlib.suppress(Exception):
            session.close()


def _orphaned(parent: int | None) -> bool:
    """A spawned agent ends with its simulator, however that ended."""
    return parent is not None and os.getppid() != parent


if __name__ == "__main__":  # pragma: no cover
    from missions.cli import main

    sys.exit(main(["agent", *sys.argv[1:]]))
