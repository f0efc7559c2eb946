"""GLoMOT: the online GNN tracker for low frame rates (../shared/papers/glomot.txt).

Each keyframe a bipartite graph joins the source nodes (tracks matched at the last keyframe plus
the buffer pool's virtual nodes) to the new detections; SMPNet scores every kept edge and a
Hungarian assignment over a threshold matches them. Modules: settings.py (GlomotSettings),
features.py (pseudo-depth, pruning, edge features), network.py (SMPNet's numpy inference and its
weight file), buffer.py (the Dynamic Node Buffer Pool), tracker.py (GlomotTracker), state.py (save
and restore). train/ holds the torch model and `fleetsight train glomot`; nothing outside train/
imports torch, so the tracker service loads none.

The package imports nothing itself (settings.py is a leaf the system config imports).
"""
