"""PnP-FT: keypoint filtering by detector confidence and skeleton consistency, then PnP.

The seed's Algorithm 1 (../shared/papers/yolpnp-ft.txt, section 3.2.2), per detection, one module
per step (`PnPFT._solve_pnp` in estimator.py runs them in this order):

  1. keypoints.py: K2D <- the detector's keypoints (validated: finite, one row per model keypoint,
     in the image), their response S;
  2. consistency.py: C(k) = alpha S(k) + beta G(k), with S the detector's confidence and
     G(k) = exp(-(1/|N(k)|) sum_{j in N(k)} | ||k - k_j|| - d_kj | / sigma), where N(k) are k's
     skeleton neighbours, d_kj their image distance with the robot model projected at a prior pose
     (the track's last pose when given, else an initial solve on all confident keypoints, in
     solve.py) and sigma = sigma_fraction x the detection's size (box diagonal, pixels);
  3. consistency.py: keep keypoints with C >= tau; with fewer than the solver's minimum (4; DLT 6),
     no pose;
  4. solve.py: match them to the model's 3D keypoints and solve PnP (optionally in RANSAC), refine
     with LM;
  5. ambiguity.py: test the planar flip for ambiguity; refinement.py: apply the optional
     ground-plane and depth priors;
  6. report.py: check the reprojection error ourselves; covariance.py: the covariance; report.py:
     the flags and the wire Pose.

Our addition (floor_solve.py): where step 3 leaves too few keypoints, or the solve fails, and the
ground-plane prior holds, (x, y, yaw) come from two or more confident keypoints on the floor
(flag `floor_solve`, counted in `floor_solves`), so a robot half out of the image keeps a pose.

Perception reads pixels only: nothing here touches the simulator's ground truth.
"""

from .consistency import KeypointScores
from .estimator import PnPFT
from .report import as_transform

__all__ = ["KeypointScores", "PnPFT", "as_transform"]
