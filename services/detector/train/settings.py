"""Training's choices the command line lists (a settings leaf: no imports, so the CLI and every
process that builds its parser can read them without loading training)."""

SCENE_MIXES = ("default", "close")
"""How camera heights are drawn: `default` uniform 0.5–2.5 m; `close` (fine-tuning for robots close
to the camera and cut by the frame border) half the sequences at 0.4–0.9 m, where robots fill and
overflow the frame, the other half as `default` so the other heights are not forgotten."""
