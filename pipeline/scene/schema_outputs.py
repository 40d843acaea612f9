"""The scene file's ``outputs:`` key: the optional ground-truth channels to write beside colour and depth.

``outputs: [normal, flow]`` (names: :data:`pipeline.formats.channels.OUTPUT_NAMES`) becomes the
channel tuple ``SceneFileSpec.outputs`` / ``Scene.outputs`` (``flow`` expanded into ``flow_forward``
and ``flow_backward``, in :data:`pipeline.formats.channels.CHANNELS` order); without the key, ``()``.
A schema type of :mod:`pipeline.scene.schema`, kept apart to keep that module small.
"""
from __future__ import annotations

from typing import Annotated

from pydantic import AfterValidator, Strict

from pipeline.formats.channels import channels_from_outputs

__all__ = ["Outputs"]

Outputs = Annotated[list[Annotated[str, Strict()]], AfterValidator(channels_from_outputs)]
"""A list of output names -> the tuple of channels (ValueError: unknown or repeated name)."""
