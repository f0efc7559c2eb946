import sys, time, zenoh
sys.path.insert(0, "tests")
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
port = sys.argv[1]
router = open_session(ZenohSettings(mode="router", listen=[f"tcp/127.0.0.1:{port}"], connect=[]))
sink = open_session(ZenohSettings(connect=[f"tcp/127.0.0.1:{port}"]))
n = [0]
sub = sink.declare_subscriber("fleetsight/**", lambda s: n.__setitem__(0, n[0] + 1))
print("ready", flush=True)
sys.stdin.read()
print("sink got", n[0], flush=True); import os; os._exit(0)
