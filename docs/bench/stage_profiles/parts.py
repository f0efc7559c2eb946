import sys, time
from pathlib import Path
HERE = Path(__file__).resolve().parent
sys.argv = ["x", "200"]
src = open(str(HERE / "prof_tracker.py")).read().split("with loopback_zenoh")[0]
exec(src)
from fleetsight.common.codec import decode_message
from fleetsight.proto.messages import Track, TrackSet, Transform
def t(name, f, n=2000):
    t0 = time.process_time()
    for _ in range(n): f()
    print(f"{name:30s} {1e3 * (time.process_time() - t0) / n:.4f} ms")
m = msgs[5]
ps = decode_message(m, PoseSet)
t("decode PoseSet", lambda: decode_message(m, PoseSet))
at = Transform(translation_m=[1.0, 0.5, 0.0], rotation_xyzw=[0.0, 0.0, 0.0, 1.0])
cov = [[0.01] * 8 for _ in range(8)]
def tracks():
    return [Track(track_id=i, class_id=0, class_name="robot", state="confirmed", pose=Transform(translation_m=[1.0, 0.5, 0.0], rotation_xyzw=[0.0, 0.0, 0.0, 1.0]), covariance=cov, age=4, hits=4, time_since_update=0) for i in range(5)]
t("5 Tracks (deepsort's)", tracks)
tr = tracks()
def build():
    return TrackSet(camera_id=ps.camera_id, seq=ps.seq, capture_ns=ps.capture_ns, stages=ps.stages, tracker="deepsort", frame_id="world", tracks=tr)
t("TrackSet()", build)
out = build()
t("with_stage", lambda: out.with_stage("tracker", 1, 2))
t("encode", lambda: out.model_dump_json(by_alias=True).encode())
print(len(out.model_dump_json()))
