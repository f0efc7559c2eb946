"""The MOTChallenge tracking benchmark: data layout, protocols, TrackEval scoring, reports."""
