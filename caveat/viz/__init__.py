"""Viewers: Rerun recordings of evaluation trials and demonstrations (:mod:`caveat.viz.recording`)."""
