"""The architecture's import rules, checked on the real modules."""

import subprocess
import sys


def test_models_and_codec_do_not_load_zenoh():
    code = "import sys, bbcs.codec, bbcs.messages, bbcs.keys; print('zenoh' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
