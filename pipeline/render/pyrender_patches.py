"""camloop's patches to pyrender, all in one place; each names the pyrender behaviour it works around.

Nothing here keeps state between calls, and nothing rewrites pyrender's files. Every patch is guarded by
a test (tests/test_gl_stack.py) that checks stock pyrender still behaves the way the patch assumes, so
an upgrade that changes it fails there first.

1. Program cache (:func:`install`). pyrender keys its shader-program cache by
   ``OpenGL.contextdata.getContext()``, which on OSMesa is a new ctypes pointer object at every call
   (equal hashes, never ``==``): every draw call compiled and linked its shaders again and kept the
   new program forever (a GL leak growing with every frame). One cache belongs to one renderer and
   one context, so the context is left out of the key.
2. Two-sided lighting (:func:`install`). pyrender's fragment shader lights every fragment with the
   front face's normal, so with culling off the back of an open surface would show only the ambient
   term. The renderer's shader cache is pointed at a copy of pyrender's own shaders (made from the
   installed files at run time, nothing vendored) whose ``mesh.frag`` flips the normal where
   ``gl_FrontFacing`` is false.
3. Culling (:func:`culling_disabled`). pyrender enables ``GL_CULL_FACE`` in its depth-only and
   segmentation passes whatever the flags and materials say, so a surface seen from behind would
   vanish there but not in colour. While the context manager is active, pyrender's
   ``glEnable(GL_CULL_FACE)`` calls turn culling off instead. (Uploading every triangle with both
   windings does the same with stock pyrender, at 1.5x the render time: llvmpipe's vertex stage is
   single-threaded.)
4. Node order (:func:`ordered_node_class`). pyrender keeps nodes in sets, and a plain node hashes by
   its memory address: the lights were then summed in the shader in an order that changed from
   process to process, and a few pixels per frame differed by one grey level between two runs (float
   addition is not associative). Small integer hashes make the set order a function of the insertion
   order alone.
5. Triangle-index shader (:func:`use_face_index_shader`). pyrender has no pass that says which triangle
   covers a pixel. A face-ID renderer's shader cache is pointed at a copy of pyrender's shaders whose
   ``segmentation.frag`` writes ``offset + gl_PrimitiveID + 1`` as 24-bit RGB, the offset (the mesh's
   first triangle index) coming in as the node's segmentation colour. The segmentation pass draws
   without lighting, blending or multisampling, so the bytes read back are the index.
6. Colour-only read-back (:func:`read_color_rgba`). ``OffscreenRenderer.render`` reads the depth
   buffer too and converts it to metres; the face-ID pass needs only the colour, read as RGBA (the
   buffer's own layout, no per-pixel repacking).
7. Culling per primitive (:func:`face_culling`). pyrender culls back faces or nothing, for all
   primitives alike in its depth-only and segmentation passes; the renderer culls per mesh, back
   or front faces (:mod:`pipeline.render.culling`). While the context manager is active, each of
   pyrender's draw calls runs with the culling state its primitive was given.

pyrender (and so OpenGL) is imported by the caller; these functions take what they patch as arguments.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["install", "two_sided_shader_dir", "culling_disabled", "face_culling", "ordered_node_class",
           "FRONT_NORMAL_LINE", "use_face_index_shader", "face_index_shader_dir", "read_color_rgba",
           "SEGMENTATION_COLOR_UNIFORM", "culling_way", "culled_as"]

FRONT_NORMAL_LINE = "vec3 n = normalize(get_normal());"
"""The line of pyrender's ``shaders/mesh.frag`` that the two-sided lighting patch extends."""
_BACK_FACE_FLIP = " if (!gl_FrontFacing) n = -n;"


def install(offscreen: Any) -> None:
    """Patch one ``pyrender.OffscreenRenderer`` (idempotent): program cache and two-sided lighting.

    Call it right after creating the renderer, before its first draw (the shaders are read when a
    program is first compiled). Leaves a renderer whose layout it does not recognise unchanged.
    """
    cache = getattr(getattr(offscreen, "_renderer", None), "_program_cache", None)
    if cache is None or not hasattr(cache, "get_program"):
        return
    _key_programs_without_context(cache)
    _use_two_sided_shaders(cache)


def _key_programs_without_context(cache: Any) -> None:
    """Patch 1: ``cache.get_program`` memoised on its arguments alone (the cache is one context's)."""
    original = cache.get_program
    if getattr(original, "_camloop_patch", False):
        return
    programs: dict[tuple, Any] = {}

    def get_program(vertex_shader, fragment_shader, geometry_shader=None, defines=None):
        key = (vertex_shader, fragment_shader, geometry_shader, tuple(sorted((defines or {}).items())))
        if key not in programs:
            programs[key] = original(vertex_shader, fragment_shader, geometry_shader, defines)
        return programs[key]

    get_program._camloop_patch = True
    cache.get_program = get_program


def two_sided_shader_dir(shader_dir: str | os.PathLike) -> Path | None:
    """Patch 2: a copy of the shader folder whose ``mesh.frag`` lights back faces with their own normal.

    Returns the copy's path (a temporary folder named by the patched source's digest, so every process
    shares it), or None when ``mesh.frag`` has no :data:`FRONT_NORMAL_LINE` to extend.
    """
    source = Path(shader_dir)
    if not (source / "mesh.frag").is_file():
        return None
    mesh_frag = (source / "mesh.frag").read_text()
    if FRONT_NORMAL_LINE not in mesh_frag:
        return None
    patched = mesh_frag.replace(FRONT_NORMAL_LINE, FRONT_NORMAL_LINE + _BACK_FACE_FLIP)
    digest = hashlib.sha256(patched.encode()).hexdigest()[:16]
    return _shader_copy(source, Path(tempfile.gettempdir()) / f"camloop-shaders-{digest}", {"mesh.frag": patched})


SEGMENTATION_COLOR_UNIFORM = "uniform vec3 color;"
"""The uniform of pyrender's ``shaders/segmentation.frag`` that carries a node's colour (patch 5 reads it)."""
_FACE_INDEX_FRAG = """#version 330 core
// camloop: the triangle index offset + gl_PrimitiveID + 1 as 24-bit RGB (0 = background).
uniform vec3 color;   // the primitive's first triangle index, 3 bytes / 255 (low byte in red)
out vec4 frag_color;
void main()
{
    uvec3 b = uvec3(round(color * 255.0));
    uint id = (b.r | (b.g << 8) | (b.b << 16)) + uint(gl_PrimitiveID) + 1u;
    frag_color = vec4(float(id & 255u), float((id >> 8) & 255u), float((id >> 16) & 255u), 255.0) / 255.0;
}
"""


def face_index_shader_dir(shader_dir: str | os.PathLike) -> Path | None:
    """Patch 5: a copy of the shader folder whose ``segmentation.frag`` writes triangle indices.

    Returns the copy's path (a temporary folder named by its digest, shared by every process), or
    None when pyrender's ``segmentation.frag`` has no :data:`SEGMENTATION_COLOR_UNIFORM`.
    """
    source = Path(shader_dir)
    frag = source / "segmentation.frag"
    if not frag.is_file() or SEGMENTATION_COLOR_UNIFORM not in frag.read_text():
        return None
    digest = hashlib.sha256(_FACE_INDEX_FRAG.encode()).hexdigest()[:16]
    return _shader_copy(source, Path(tempfile.gettempdir()) / f"camloop-face-shaders-{digest}",
                        {"segmentation.frag": _FACE_INDEX_FRAG})


def use_face_index_shader(offscreen: Any) -> bool:
    """Point one renderer's shader cache at :func:`face_index_shader_dir`; False when it cannot be."""
    cache = getattr(getattr(offscreen, "_renderer", None), "_program_cache", None)
    shader_dir = getattr(cache, "shader_dir", None)
    if shader_dir is None:
        return False
    if Path(shader_dir).name.startswith("camloop-face-shaders-"):
        return True
    target = face_index_shader_dir(shader_dir)
    if target is None:
        return False
    cache.shader_dir = str(target)
    return True


def _shader_copy(source: Path, target: Path, replaced: dict[str, str]) -> Path:
    """``source``'s shaders copied into ``target`` with some files' text replaced (atomic per file)."""
    target.mkdir(exist_ok=True)
    for shader in source.iterdir():
        if shader.is_file() and not (target / shader.name).exists():
            text = replaced.get(shader.name, None)
            text = shader.read_text() if text is None else text
            tmp = target / f".{shader.name}.{os.getpid()}"
            tmp.write_text(text)
            os.replace(tmp, target / shader.name)       # atomic: worker processes may race here
    return target


def read_color_rgba(offscreen: Any, scene: Any, flags: Any, seg_node_map: Any = None) -> Any:
    """Patch 6: draw ``scene`` and read only its colour buffer: (H, W, 4) uint8, top row first.

    Where the platform renders into framebuffer objects (EGL), pyrender's own ``render`` is used
    and its RGB gets an opaque alpha.
    """
    import numpy as np

    platform = offscreen._platform
    if platform.supports_framebuffers():
        color, _ = offscreen.render(scene, flags=flags, seg_node_map=seg_node_map)
        return np.dstack([color[..., :3], np.full(color.shape[:2], 255, np.uint8)])
    from OpenGL.GL import (
        GL_FRONT,
        GL_READ_FRAMEBUFFER,
        GL_RGBA,
        GL_UNSIGNED_BYTE,
        glBindFramebuffer,
        glReadBuffer,
        glReadPixels,
    )

    platform.make_current()
    try:
        renderer = offscreen._renderer
        renderer.viewport_width, renderer.viewport_height = offscreen.viewport_width, offscreen.viewport_height
        renderer.render(scene, flags, seg_node_map)
        glBindFramebuffer(GL_READ_FRAMEBUFFER, 0)
        glReadBuffer(GL_FRONT)
        data = glReadPixels(0, 0, offscreen.viewport_width, offscreen.viewport_height, GL_RGBA, GL_UNSIGNED_BYTE)
    finally:
        platform.make_uncurrent()
    rgba = np.frombuffer(data, dtype=np.uint8).reshape(offscreen.viewport_height, offscreen.viewport_width, 4)
    return rgba[::-1]


def _use_two_sided_shaders(cache: Any) -> None:
    shader_dir = getattr(cache, "shader_dir", None)
    if shader_dir is None or Path(shader_dir).name.startswith("camloop-shaders-"):
        return
    target = two_sided_shader_dir(shader_dir)
    if target is not None:
        cache.shader_dir = str(target)


@contextmanager
def culling_disabled(pyrender: Any) -> Iterator[None]:
    """Patch 3: within the block, pyrender's ``glEnable(GL_CULL_FACE)`` calls disable culling instead.

    Wrap the draw calls of a two-sided renderer (``RenderFlags.SKIP_CULL_FACES`` covers the colour
    pass only). pyrender's module attribute is restored on exit, so other renderers are not affected.
    """
    from OpenGL.GL import GL_CULL_FACE, glDisable

    module = pyrender.renderer
    stock = module.glEnable

    def glEnable(cap):
        # Disable rather than skip: the context may hold culling from a draw outside the block.
        if cap == GL_CULL_FACE:
            glDisable(cap)
        else:
            stock(cap)

    module.glEnable = glEnable
    try:
        yield
    finally:
        module.glEnable = stock


@contextmanager
def face_culling(pyrender: Any, offscreen: Any, cull_of: dict[int, str]) -> Iterator[None]:
    """Patch 7: within the block, every primitive that ``offscreen`` draws is drawn with the culling
    ``cull_of[id(primitive)]`` (``"back"``, ``"front"`` or ``"none"``; missing: ``"none"``).

    pyrender sets the culling state in ``Renderer._bind_and_draw_primitive`` and then draws with
    ``glDrawElementsInstanced`` / ``glDrawArraysInstanced``: the state is set again right before
    those calls, whatever pyrender chose, in every pass. Restored on exit.
    """
    from OpenGL.GL import GL_BACK, GL_CULL_FACE, GL_FRONT, glCullFace, glDisable, glEnable

    module = pyrender.renderer
    inner = offscreen._renderer
    stock_bind = inner._bind_and_draw_primitive
    stock_elements, stock_arrays = module.glDrawElementsInstanced, module.glDrawArraysInstanced
    faces = {"back": GL_BACK, "front": GL_FRONT}
    current = ["none"]

    def apply() -> None:
        face = faces.get(current[0])
        if face is None:
            glDisable(GL_CULL_FACE)
        else:
            glEnable(GL_CULL_FACE)
            glCullFace(face)

    def draw_elements(*args):
        apply()
        return stock_elements(*args)

    def draw_arrays(*args):
        apply()
        return stock_arrays(*args)

    def bind_and_draw(primitive, pose, program, flags):
        current[0] = cull_of.get(id(primitive), "none")
        return stock_bind(primitive=primitive, pose=pose, program=program, flags=flags)

    module.glDrawElementsInstanced, module.glDrawArraysInstanced = draw_elements, draw_arrays
    inner._bind_and_draw_primitive = bind_and_draw
    try:
        yield
    finally:
        module.glDrawElementsInstanced, module.glDrawArraysInstanced = stock_elements, stock_arrays
        del inner._bind_and_draw_primitive


def ordered_node_class(pyrender: Any) -> type:
    """Patch 4: a ``pyrender.Node`` subclass hashed by an ``order`` integer given at construction.

    ``OrderedNode(order, matrix=..., mesh=...)``; give each node of a scene its insertion index, so
    pyrender's node sets iterate in the same order in every process.
    """

    class OrderedNode(pyrender.Node):
        __eq__ = object.__eq__

        def __init__(self, order: int, **kwargs: Any):
            self._camloop_order = int(order)
            super().__init__(**kwargs)

        def __hash__(self) -> int:
            return self._camloop_order

    return OrderedNode


def culling_way(modes: Any) -> str:
    """How a view with these per-mesh culling modes draws: ``"culled"`` (every mesh's back faces: stock
    pyrender), ``"two-sided"`` (nothing culled: patch 3) or ``"per mesh"`` (patch 7)."""
    modes = tuple(modes)
    if all(m == "back" for m in modes):
        return "culled"
    return "two-sided" if all(m == "none" for m in modes) else "per mesh"


@contextmanager
def culled_as(pyrender: Any, offscreen: Any, way: str, cull_of: dict[int, str]) -> Iterator[None]:
    """Within the block, ``offscreen``'s draws cull as :func:`culling_way`'s ``way`` says (``cull_of``:
    the mode of each primitive, for ``"per mesh"``)."""
    if way == "culled":
        yield
    elif way == "two-sided":
        with culling_disabled(pyrender):
            yield
    else:
        with face_culling(pyrender, offscreen, cull_of):
            yield

