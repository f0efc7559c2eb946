"""Training SMPNet in torch (`fleetsight train glomot`): data.py samples labelled frame-pair
graphs, model.py is the torch twin of network.py's forward pass, loop.py trains and exports."""
