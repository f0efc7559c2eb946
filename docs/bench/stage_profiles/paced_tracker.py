"""Process CPU per handled PoseSet of TrackerService.run() fed at HZ by a child process for S s."""
import sys, time, os, subprocess, threading
from pathlib import Path
HERE = Path(__file__).resolve().parent
sys.path.insert(0, "tests")
from support import free_port
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
from fleetsight.common.runtime import ServiceRuntime
from fleetsight.tracker.service import TrackerService
from fleetsight.tracker.settings import TrackerSettings
hz, S = float(sys.argv[1]), float(sys.argv[2])
port = free_port()
child = subprocess.Popen([sys.executable, str(HERE / "pub_poses.py"), str(port), str(hz), str(S)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
while child.stdout.readline().strip() != "ready": pass
session = open_session(ZenohSettings(connect=[f"tcp/127.0.0.1:{port}"]))
runtime = ServiceRuntime(session, "tracker", "prof"); runtime.start()
service = TrackerService(runtime, TrackerSettings(input="poses"))
th = threading.Thread(target=service.run); th.start()
time.sleep(1.0)
idle0 = time.process_time(); time.sleep(3); idle = (time.process_time() - idle0) / 3
child.stdin.write("go\n"); child.stdin.flush()
time.sleep(1); p0 = runtime.counters.processed; t0 = time.process_time()
time.sleep(S - 2); cpu = time.process_time() - t0; n = runtime.counters.processed - p0
print(f"idle {1e3 * idle:.2f} ms CPU per s; fed: CPU per frame {1e3 * cpu / n:.3f} ms over {n} frames, rejected {dict(runtime.counters.rejected_by_reason)} errors {runtime.counters.errors}", flush=True)
os._exit(0)
