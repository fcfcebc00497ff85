"""The architecture's import rules, checked on the real modules."""

import subprocess
import sys


def test_models_and_codec_do_not_load_zenoh():
    code = "import sys, bbcs.codec, bbcs.messages, bbcs.keys; print('zenoh' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_the_aiip_does_not_depend_on_the_simulator():
    code = ("import sys, aiip_core.homography, aiip_core.georef, aiip_services.stabilise_service; "
            "print(sorted(m for m in sys.modules if m.startswith('uav_agents')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
