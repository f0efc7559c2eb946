"""The camera-height mixes training can render (no imports: the CLI lists them as choices)."""

SCENE_MIXES = ("default", "close")
"""How camera heights are drawn: `default` uniform 0.5–2.5 m; `close` (fine-tuning for robots close
to the camera and cut by the frame border) half the sequences at 0.4–0.9 m, where robots fill and
overflow the frame, the other half as `default` so the other heights are not forgotten."""
