"""CPU per published frame of the camera service over the bench's 640x480 recording (images source, bgr8)."""
import cProfile, pstats, sys, time, os
from pathlib import Path
HERE = Path(__file__).resolve().parent
sys.path.insert(0, "tests")
from support import loopback_zenoh
from fleetsight.common.runtime import ServiceRuntime
from fleetsight.camera.service import CameraService
from fleetsight.camera.settings import CameraSettings
from fleetsight.camera.sources.files import ImagesSource

N = int(sys.argv[1]) if len(sys.argv) > 1 else 600
folder = os.path.expanduser(sys.argv[2] if len(sys.argv) > 2 and not sys.argv[2].startswith("-") else "~/.cache/fleetsight/bench/640x480-r5-f150-s0/img1")
import subprocess
from support import free_port
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
port = free_port()
child = subprocess.Popen([sys.executable, str(HERE / "router_sink.py"), str(port)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
child.stdout.readline()
got = [0]
session = open_session(ZenohSettings(connect=[f"tcp/127.0.0.1:{port}"]))
if True:
    time.sleep(0.5)
    runtime = ServiceRuntime(session, "camera", "prof")
    settings = CameraSettings.model_validate({"id": "cam0", "source": {"type": "images", "path": folder, "fps": 30, "loop": True}})
    source = ImagesSource(settings.source)
    source.open()
    service = CameraService(runtime, settings, source)
    for _ in range(50):
        service._publish_next()
    t0 = time.process_time()
    if "--profile" in sys.argv:
        pr = cProfile.Profile(time.process_time)
        pr.enable()
        for _ in range(N): service._publish_next()
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(20)
    else:
        for _ in range(N): service._publish_next()
    cpu = time.process_time() - t0
    time.sleep(0.5)
    print(f"CPU per frame {1e3 * cpu / N:.3f} ms", child.communicate("")[0].strip(), flush=True); os._exit(0)
