"""CPU per handled PoseSet in the tracker service (DeepSORT, 5 robots), real runtime on loopback Zenoh."""
import cProfile, pstats, sys, time, math
sys.path.insert(0, "tests")
from support import loopback_zenoh
from fleetsight.common.codec import encode_message
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.proto import keys
from fleetsight.proto.messages import Pose, PoseSet, Transform, Stage, PoseFailure
from fleetsight.tracker.service import TrackerService
from fleetsight.tracker.settings import TrackerSettings

T0 = time.time_ns() - 3_600_000_000_000
N = int(sys.argv[1]) if len(sys.argv) > 1 else 1500
ROBOTS = 5
def poseset(seq):
    t = seq / 30
    poses = []
    for r in range(ROBOTS):
        x, y = 0.3 * r + 0.2 * math.cos(t + r), 0.5 + 0.2 * math.sin(t + r)
        yaw = 0.3 * t + r
        q = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
        w = Transform(translation_m=[x, y, 0.05], rotation_xyzw=q)
        c = Transform(translation_m=[x - 0.7, y - 0.4, 1.5], rotation_xyzw=[1.0, 0.0, 0.0, 0.0])
        cov = [[(1e-6 if i == j else 1e-8) * (1.0 + 0.01 * r) for j in range(6)] for i in range(6)]
        poses.append(Pose(detection_index=r, class_id=0, class_name="robot", score=0.93, camera=c, world=w,
                          reprojection_error_px=0.61, keypoints_used=11, covariance=cov, flags=[]))
    base = T0 + int(t * 1e9)
    stages = [Stage(name=n, start_ns=base + i * 1000, end_ns=base + i * 1000 + 500) for i, n in enumerate(["camera", "detector", "pose"])]
    return PoseSet(camera_id="cam0", seq=seq, capture_ns=base, stages=stages, solver="pnp_ft", poses=poses,
                   failures=[])

msgs = [encode_message(poseset(i)) for i in range(N)]
print("poseset bytes", len(msgs[0]))
with loopback_zenoh(1) as (session,):
    runtime = ServiceRuntime(session, "tracker", "prof")
    service = TrackerService(runtime, TrackerSettings(input="poses"))
    key = keys.data_key("cam0", "poses")
    def loop(lo, hi):
        for i in range(lo, hi):
            service.handle(InboundSample(key, msgs[i], "application/json", None, time.time_ns()))
    loop(0, 100)
    t0 = time.process_time()
    if "--profile" in sys.argv:
        pr = cProfile.Profile(time.process_time)
        pr.enable(); loop(100, N); pr.disable()
        pstats.Stats(pr).sort_stats("cumulative").print_stats(45)
    else:
        loop(100, N)
    cpu = time.process_time() - t0
    print(f"CPU per frame {1e3 * cpu / (N - 100):.3f} ms")
