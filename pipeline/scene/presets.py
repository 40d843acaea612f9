"""Sensor presets of the scene file: ``noise: {preset: ...}`` and ``depth_sensor: {preset: ...}``.

A preset is a named set of scene-file keys; the schema (:mod:`pipeline.scene.schema`) expands it and
lets keys given in the file override it, so a preset passes the same checks as the user's own keys.

Sources
-------
``kinect_v1`` (Microsoft Kinect for Xbox 360 / PrimeSense structured light)
    axial and lateral: C. V. Nguyen, S. Izadi, D. Lovell, "Modeling Kinect Sensor Noise for Improved 3D
    Reconstruction and Tracking", 3DIMPVT 2012 (sigma_z and sigma_L of :mod:`pipeline.render.noise`).
    Quantization: disparity in 1/8 pixel units, IR projector-camera baseline about 7.5 cm
    (K. Konolige, P. Mihelich, "Technical description of Kinect calibration",
    wiki.ros.org/kinect_calibration/technical; K. Khoshelham,
    S. O. Elberink, "Accuracy and Resolution of Kinect Depth Data", Sensors 12(2), 2012: the step is
    about 7 cm at 5 m). Range 0.8-4.0 m: the Kinect for Windows SDK's default range. Grazing cut-off
    80 degrees: a modelling choice (Nguyen et al. measure up to about 80 degrees, where sigma_L and
    sigma_z diverge). Depth camera: the TUM RGB-D benchmark's calibration of its Freiburg 1 IR camera
    (fx 591.1, fy 590.1, cx 331.0, cy 234.0, d = -0.0410 0.3286 0.0087 0.0051 -0.5643; TUM file formats
    page, "Intrinsic Camera Calibration of the Kinect"), 2.5 cm beside the colour camera (the IR camera
    sits on the device's left of the RGB camera, ROS openni_launch's camera_depth_frame -> camera_rgb_frame).
``realsense_d435`` (Intel RealSense D435 active stereo)
    axial: Intel's depth RMS law ``RMS = z^2 subpixel_rms / (f B)`` with subpixel_rms = 0.08 px, f = 430 px
    (848x480) and B = 50 mm ("Tuning depth cameras for best performance", Intel RealSense white paper;
    D400 datasheet: baseline 50 mm) -> b = 0.08 / (430 * 0.05) = 0.00372 per metre. Quantization:
    librealsense's disparity has 5 fractional bits (1/32 pixel, src/proc/disparity-transform.cpp).
    Range 0.2-10 m (datasheet: min-Z about 0.2 m at 848x480, ideal range to 3 m, usable beyond).
    Depth camera: 848x480, fx = fy = 430 (HFOV 89.2 x VFOV 58.3 degrees, inside the datasheet's
    87 +- 3 x 58 +- 1), no distortion (the D4 ASIC outputs rectified depth); the RGB camera is about
    15 mm from the left imager (the depth origin), so ``T_color_depth`` translates by +15 mm in x.
    No lateral model (no published figure): enable ``lateral`` yourself.
Presets are nominal figures, not a calibration of your device: override any key in the scene file.
"""
from __future__ import annotations

from typing import Any

__all__ = ["NOISE_PRESETS", "DEPTH_SENSOR_PRESETS"]

NOISE_PRESETS: dict[str, dict[str, dict[str, float] | None]] = {
    "kinect_v1": {
        "lateral": {"a_px": 0.8, "b_px": 0.035, "edge_ratio": 0.05},
        "axial": {"a": 0.0012, "b": 0.0019, "z0": 0.4, "c": 0.0001},
        "quantization": {"baseline": 0.075, "subpixel": 0.125},
        "grazing": {"max_angle_deg": 80.0},
        "range": {"min": 0.8, "max": 4.0},
        "dark": None,
    },
    "realsense_d435": {
        "lateral": None,
        "axial": {"a": 0.0, "b": 0.08 / (430.0 * 0.05), "z0": 0.0, "c": 0.0},
        "quantization": {"baseline": 0.05, "subpixel": 1.0 / 32.0},
        "grazing": {"max_angle_deg": 80.0},
        "range": {"min": 0.2, "max": 10.0},
        "dark": None,
    },
}
"""Noise parameters per sensor (sources: the module docstring); None = that model off."""

DEPTH_SENSOR_PRESETS: dict[str, dict[str, Any]] = {
    "kinect_v1": {
        "width": 640, "height": 480, "fx": 591.1, "fy": 590.1, "cx": 331.0, "cy": 234.0,
        "distortion": [-0.0410, 0.3286, 0.0087, 0.0051, -0.5643],
        "T_color_depth": {"translation": [-0.025, 0.0, 0.0], "rotation_wxyz": [1.0, 0.0, 0.0, 0.0]},
    },
    "realsense_d435": {
        "width": 848, "height": 480, "fx": 430.0, "fy": 430.0, "cx": 423.5, "cy": 239.5,
        "T_color_depth": {"translation": [0.015, 0.0, 0.0], "rotation_wxyz": [1.0, 0.0, 0.0, 0.0]},
    },
}
"""Depth camera intrinsics and pose in the colour frame per sensor (sources: the module docstring)."""
