"""Geometry: SO(3), SE(3)/Sim(3), the pinhole camera and lens distortion (pure numpy)."""
