import sys, time, os
from pathlib import Path
HERE = Path(__file__).resolve().parent
sys.argv = ["x", "700"] + sys.argv[1:]
port = sys.argv[2]; hz = float(sys.argv[3]); seconds = float(sys.argv[4])
src = open(str(HERE / "prof_tracker.py")).read().split("with loopback_zenoh")[0]
exec(src)
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
router = open_session(ZenohSettings(mode="router", listen=[f"tcp/127.0.0.1:{port}"], connect=[]))
pub_s = open_session(ZenohSettings(connect=[f"tcp/127.0.0.1:{port}"]))
pub = pub_s.declare_publisher("fleetsight/cam0/poses")
print("ready", flush=True)
sys.stdin.readline()
t0 = time.monotonic(); i = 0
while time.monotonic() - t0 < seconds and i < len(msgs):
    # re-stamp relative to now so the ingress' future check passes (msgs were made an hour back)
    pub.put(msgs[i], encoding="application/json;fleetsight.poseset.v1"); i += 1
    time.sleep(max(0, t0 + i / hz - time.monotonic()))
print("sent", i, flush=True); os._exit(0)
