"""Depth-camera perception (paper Sect. IV): camera model, robot self-filter, human points, contact localization."""
