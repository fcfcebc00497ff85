"""`comets command`: a command sent to a running agent through the blackboard, its acknowledgement awaited."""

import subprocess
import sys
import threading
import time

from bbcs import keys
from uav_agents.agent import Agent
from uav_agents.scenario import load_scenario


def test_a_command_is_applied_or_rejected_and_the_user_is_told(board_factory, endpoint, store_factory):
    agent = Agent(board_factory("agent-heron"), load_scenario("gestosa_g520"), "heron", speed=1.0, duration_s=120.0,
                  start_ns=time.time_ns())
    thread = threading.Thread(target=agent.run, daemon=True)
    thread.start()
    watcher = board_factory("watcher")
    try:
        assert watcher.wait_for_presence("agent", "heron", 20)
        assert watcher.wait_for_subscribers(keys.command("demo", "heron", "look_at"))

        def comets_command(*args):
            return subprocess.run([sys.executable, "-m", "bbcs", "command", "heron", *args, "-e", endpoint,
                                   "--mode", "client"], capture_output=True, text=True, timeout=60)

        applied = comets_command("look_at", "--target", "50,50,0", "--dwell", "5")
        assert applied.returncode == 0, applied.stderr
        assert applied.stdout.startswith("heron applied look_at (cli-") and "visual to pan" in applied.stdout
        assert "no store has" in applied.stderr                  # told: nothing keeps the command
        store_factory(watcher)
        kept = comets_command("hold")
        assert kept.returncode == 0 and "heron applied hold" in kept.stdout and "no store has" not in kept.stderr
        rejected = comets_command("gimbal", "--camera", "ir", "--pan", "10", "--tilt", "-30")
        assert rejected.returncode == 1 and "heron has no camera 'ir'" in rejected.stdout
        bad = comets_command("gimbal", "--pan", "10")
        assert bad.returncode == 2 and "command 'gimbal' needs tilt_deg" in " ".join(bad.stderr.split())
        # nobody, though the store subscribes to every key
        nobody = subprocess.run([sys.executable, "-m", "bbcs", "command", "kite", "hold", "--wait", "2", "-e", endpoint,
                                 "--mode", "client"], capture_output=True, text=True, timeout=60)
        assert nobody.returncode == 3 and "nobody listens on comets/demo/uav/kite/cmd/hold" in nobody.stderr
    finally:
        agent.stop()
        thread.join(30)
    assert agent.commands_applied == 2
