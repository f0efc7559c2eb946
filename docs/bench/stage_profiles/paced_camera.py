"""Process CPU per frame of CameraService.run() paced at 30 fps for S seconds (router+sink in a child)."""
import sys, time, os, subprocess, threading
from pathlib import Path
HERE = Path(__file__).resolve().parent
sys.path.insert(0, "tests")
from support import free_port
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
from fleetsight.common.runtime import ServiceRuntime
from fleetsight.camera.service import CameraService
from fleetsight.camera.settings import CameraSettings
from fleetsight.camera.sources.files import ImagesSource
S = float(sys.argv[1]); folder = os.path.expanduser(sys.argv[2])
port = free_port()
child = subprocess.Popen([sys.executable, str(HERE / "router_sink.py"), str(port)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
child.stdout.readline()
session = open_session(ZenohSettings(connect=[f"tcp/127.0.0.1:{port}"]))
runtime = ServiceRuntime(session, "camera", "prof"); runtime.start()
settings = CameraSettings.model_validate({"id": "cam0", "source": {"type": "images", "path": folder, "fps": 30, "loop": True}})
service = CameraService(runtime, settings, ImagesSource(settings.source))
acc = [0.0, 0.0]
src = service.source; orig_read = src.read
def read():
    t = time.thread_time(); r = orig_read(); acc[0] += time.thread_time() - t; return r
src.read = read
orig_pub = runtime.publish_bytes
def pub(*a):
    t = time.thread_time(); orig_pub(*a); acc[1] += time.thread_time() - t
runtime.publish_bytes = pub
th = threading.Thread(target=service.run); th.start()
time.sleep(2); f0 = service._seq; t0 = time.process_time(); acc[:] = [0.0, 0.0]
time.sleep(S); cpu = time.process_time() - t0; frames = service._seq - f0
runtime.close(); th.join()
print(f"read {1e3*acc[0]/frames:.3f} ms, publish {1e3*acc[1]/frames:.3f} ms; paced: CPU per frame {1e3 * cpu / frames:.3f} ms over {frames} frames", child.communicate("")[0].strip(), flush=True)
os._exit(0)
