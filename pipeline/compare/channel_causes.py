"""Named causes of a failing ground-truth channel: the classic mistakes, each tested on its worst frame.

A hypothesis transforms the ray cast's truth the way the mistake would and *explains* the file when
the file then passes that channel's angle or end-point checks (median and p99 within their
tolerances) while it fails them against the truth:

normals
    ``normals_world_frame`` (the world-frame normal ``R n`` written instead of the camera-frame
    one), ``normals_opengl_axes`` (camera axes of OpenGL: y and z negated), ``normals_not_flipped``
    (the triangle's winding normal, not turned toward the camera: wrong exactly where a surface is
    seen from behind);
flow
    ``flow_sign_flipped`` (``-(du, dv)``: the displacement measured the wrong way round) and
    ``flow_direction_swapped`` (forward holds the flow to the previous frame, or backward to the next).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.compare.channel_check import ChannelCheck, ChannelResults
from pipeline.compare.channels import flow_figures, normal_figures, rows_times
from pipeline.compare.figures import Cause, figure_text
from pipeline.formats.channels import FLOW_BACKWARD, FLOW_CHANNELS, FLOW_FORWARD, flow_target

__all__ = ["channel_causes", "NORMAL_CAUSES", "FLOW_CAUSES"]

NORMAL_CAUSES = ("normals_world_frame", "normals_opengl_axes", "normals_not_flipped")
FLOW_CAUSES = ("flow_sign_flipped", "flow_direction_swapped")
_GL_AXES = np.array([1.0, -1.0, -1.0])


def channel_causes(check: ChannelCheck, results: ChannelResults) -> list[Cause]:
    """The named causes that explain each failing channel (module docstring)."""
    causes: list[Cause] = []
    for channel in results.failed:
        i = results.worst(channel)
        if i is None:
            continue
        causes += _flow_causes(check, channel, i) if channel in FLOW_CHANNELS else _normal_causes(check, channel, i)
    return causes


def _normal_causes(check: ChannelCheck, channel: str, i: int) -> list[Cause]:
    T = check.seq.T_world_cam[i]
    R = T[:3, :3]
    _, face = check.cast(i)
    truth = check.normal_oracle(i, channel)
    normals, surface = check.files.load_normals(channel, i)
    tol, eps = check.tol, check.edge_eps_px
    observed, _ = normal_figures(check.caster, T, face, truth, normals, surface, eps)
    # The winding side: where the truth was turned toward the camera, turn it back.
    hit = face >= 0
    d = check.caster.dirs_cam.reshape(face.shape + (3,))
    n_wind = np.zeros_like(truth)
    n_wind[hit] = rows_times(check.caster.face_normals[face[hit]], R)
    away = np.einsum("hwk,hwk->hw", n_wind, d) > 0
    winding = np.where(away[..., None], -truth, truth)
    hypotheses = (
        ("normals_world_frame", rows_times(truth, R.T),
         f"{channel}/ holds world-frame normals (R n), not camera-frame ones"),
        ("normals_opengl_axes", truth * _GL_AXES,
         f"{channel}/ holds normals in OpenGL camera axes (y and z negated), not OpenCV's"),
        ("normals_not_flipped", winding,
         f"{channel}/ keeps each triangle's winding normal instead of turning it toward the camera: it points "
         f"away on the {int((away & hit).sum())} pixels where a surface is seen from behind"),
    )
    out = []
    for name, hyp, text in hypotheses:
        if name == "normals_not_flipped" and not (away & hit).any():
            continue
        figs, _ = normal_figures(check.caster, T, face, hyp, normals, surface, eps)
        if (figs.excess_median_deg is not None and figs.excess_median_deg <= tol.normal_median_deg
                and figs.excess_p99_deg is not None and figs.excess_p99_deg <= tol.normal_p99_deg):
            out.append(Cause(name=name, frame=i, message=(
                f"frame {i}: {text} (against that model: median {figure_text(figs.median_deg, '.4f')} deg, p99 "
                f"{figure_text(figs.p99_deg, '.4f')} deg; against the ray cast: median "
                f"{figure_text(observed.median_deg, '.3f')} deg, p99 {figure_text(observed.p99_deg, '.3f')} deg)")))
    return out


def _flow_causes(check: ChannelCheck, channel: str, i: int) -> list[Cause]:
    T = check.seq.T_world_cam[i]
    _, face = check.cast(i)
    file_flow, file_valid = check.files.load_flow(channel, i)
    tol, eps = check.tol, check.edge_eps_px
    j = flow_target(channel, i, len(check.seq))
    truth = check.flow_oracle(i, j, channel)
    observed, _ = flow_figures(check.caster, T, face, truth, file_flow, file_valid, eps)
    other = FLOW_BACKWARD if channel == FLOW_FORWARD else FLOW_FORWARD
    hypotheses = [("flow_sign_flipped", replace(truth, flow=-truth.flow),
                   f"{channel}/ holds -(du, dv): the displacement to frame {j} with its sign flipped")]
    k = flow_target(other, i, len(check.seq))
    if k is not None:
        hypotheses.append(("flow_direction_swapped", check.flow_oracle(i, k, channel),
                           f"{channel}/ holds the flow from frame {i} to frame {k}, not to frame {j}: "
                           "forward and backward swapped"))
    out = []
    for name, hyp, text in hypotheses:
        figs, _ = flow_figures(check.caster, T, face, hyp, file_flow, file_valid, eps)
        if (figs.excess_median_px is not None and figs.excess_median_px <= tol.flow_epe_median_px
                and figs.excess_p99_px is not None and figs.excess_p99_px <= tol.flow_epe_p99_px):
            out.append(Cause(name=name, frame=i, message=(
                f"frame {i}: {text} (against that model: EPE median {figure_text(figs.epe_median_px, '.2e')} px, "
                f"p99 {figure_text(figs.epe_p99_px, '.2e')} px; against the truth: median "
                f"{figure_text(observed.epe_median_px, '.3f')} px)")))
    return out
