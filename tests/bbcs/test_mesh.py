"""Routers in a mesh, as on several hosts (docs/deploy.md): `comets router --connect` to a peer router; a
client of one router reaches the subscribers of another, two hops away."""

import signal
import subprocess
import sys

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Fifo


def test_three_routers_linked_in_a_chain_carry_samples_end_to_end():
    a, b, c = (f"tcp/127.0.0.1:{testing.free_port()}" for _ in range(3))
    routers = [subprocess.Popen([sys.executable, "-m", "bbcs", "router", "-l", listen, *connect, "--name", name],
                                stderr=subprocess.PIPE, text=True)
               for name, listen, connect in (("vehicles", a, []), ("ground-1", b, ["--connect", a]),
                                             ("ground-2", c, ["--connect", b]))]
    try:
        for router in routers:
            assert "listening on" in router.stderr.readline()
        with Blackboard(testing.client_settings(a), component="uav") as uav, \
                Blackboard(testing.client_settings(c), component="ground") as ground:
            with ground.subscribe(keys.telemetry("demo", "*"), m.Telemetry, Fifo(64)) as received:
                assert uav.wait_for_subscribers(keys.telemetry("demo", "karma"), timeout=30)
                first = None                     # the routers may still be joining: the first samples may be lost
                for _ in range(40):
                    uav.put(keys.telemetry("demo", "karma"), testing.telemetry("karma", east_m=0.0))
                    if (first := received.recv(timeout=0.5)) is not None:
                        break
                assert first is not None
                while received.recv(timeout=0.5) is not None:     # those put while the first was on its way
                    pass
                for east in (1.0, 2.0, 3.0):                      # joined: nothing lost, in order
                    uav.put(keys.telemetry("demo", "karma"), testing.telemetry("karma", east_m=east))
                got = [received.recv(timeout=10) for _ in range(3)]
        assert [e.message.position_enu_m[0] for e in got] == [1.0, 2.0, 3.0]
    finally:
        for router in routers:
            router.send_signal(signal.SIGINT)
        for router in routers:
            assert router.wait(20) == 0
