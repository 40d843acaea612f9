"""pipeline.render.culling: which faces of each mesh can be culled without changing a pixel.

Oracles: meshes whose topology and orientation are known by construction (trimesh boxes, inverted
boxes, open quads), the two-sided render of the same scene (culling must not change its depth), and
camloop compare (which must stay exact and follow the per-mesh record).
"""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import trimesh

from pipeline.geometry.camera import Intrinsics, look_at
from pipeline.render.culling import (
    CameraPath,
    choose_culling,
    closed_orientation,
    culled_sides,
    culling_record,
    near_plane_radius,
    recorded_culling,
    winding_numbers,
)

INTR = Intrinsics(160, 120, 150.0, 150.0, 79.5, 59.5)


def _box(extents=(1.0, 1.0, 1.0), centre=(0.0, 0.0, 0.0), inward=False) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(centre)
    if inward:
        box.invert()
    return box


def _split_per_face(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The same surface with its own three vertices per triangle (as a glTF file splits texture seams)."""
    return trimesh.Trimesh(mesh.triangles.reshape(-1, 3), np.arange(3 * len(mesh.faces)).reshape(-1, 3),
                           process=False)


def _paths(*centres, target=(0.0, 0.0, 0.0)) -> list[CameraPath]:
    poses = np.stack([look_at(c, target if np.linalg.norm(np.subtract(c, target)) > 0 else (0, 1, 0))
                      for c in centres])
    return [CameraPath(poses, INTR)]


# ----------------------------------------------------------------------------- topology

def test_closed_orientation_knows_outward_inward_open_and_mixed_surfaces():
    box = _box()
    assert closed_orientation(box.vertices, box.faces) == 1
    assert closed_orientation(_box(inward=True).vertices, _box(inward=True).faces) == -1
    # Split vertices at the same positions are one surface still.
    split = _split_per_face(box)
    assert closed_orientation(split.vertices, split.faces) == 1
    # One triangle missing: open.
    assert closed_orientation(box.vertices, box.faces[1:]) == 0
    # One triangle wound the other way: inconsistent.
    flipped = box.faces.copy()
    flipped[0] = flipped[0, ::-1]
    assert closed_orientation(box.vertices, flipped) == 0
    # Two parts, both outward: closed and outward; one of each: mixed.
    two = trimesh.util.concatenate([_box(), _box(centre=(3, 0, 0))])
    assert closed_orientation(two.vertices, two.faces) == 1
    mixed = trimesh.util.concatenate([_box(), _box(centre=(3, 0, 0), inward=True)])
    assert closed_orientation(mixed.vertices, mixed.faces) == 0
    # A sheet of two coincident triangles wound opposite ways is closed but encloses nothing.
    sheet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    assert closed_orientation(sheet, [[0, 1, 2], [0, 2, 1]]) == 0
    # Vertices that differ in the last bits are not shared (the GPU may crack between them).
    nudged = split.vertices.copy()
    nudged[0] += 1e-12
    assert closed_orientation(nudged, split.faces) == 0


def test_winding_numbers_are_one_inside_zero_outside_and_minus_one_inside_an_inward_box():
    box, room = _box(), _box(inward=True)
    points = [[0.1, 0.2, -0.1], [2.0, 0.0, 0.0], [0.0, 0.0, 0.6]]
    np.testing.assert_allclose(winding_numbers(points, box.vertices, box.faces), [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(winding_numbers(points, room.vertices, room.faces), [-1, 0, 0], atol=1e-9)


def test_near_plane_radius_reaches_the_image_corners():
    # Corners at pixel -0.5 and 159.5: (80 / 150, 60 / 150) in normalised coordinates.
    expected = 0.5 * np.sqrt(1 + (80 / 150) ** 2 + (60 / 150) ** 2)
    assert near_plane_radius(INTR, 0.5) == pytest.approx(expected)


# ----------------------------------------------------------------------------- the decision

def test_a_closed_outward_mesh_seen_from_outside_has_its_back_faces_culled(monkeypatch):
    from pipeline.render import culling

    assert choose_culling([_box()], _paths([3, 0.5, 1], [-2, -2, 1.5], [0.2, 3, -1]), 0.01) == ("back",)
    # Large inputs take their clearances from the exact BVH distance: the same answers.
    monkeypatch.setattr(culling, "_BRUTE_FORCE_PAIRS", 0)
    assert choose_culling([_box()], _paths([3, 0.5, 1], [-2, -2, 1.5], [0.2, 3, -1]), 0.01) == ("back",)
    assert choose_culling([_box()], _paths([0.505, 0.0, 0.0], target=(3.0, 0.0, 0.0)), 0.01) == ("none",)


def test_a_camera_inside_a_closed_mesh_culls_the_side_it_cannot_see_first():
    # Inside an outward box the inner faces are back faces: the front faces are culled.
    inside = _paths([0.1, 0.0, 0.0], [-0.2, 0.1, 0.1], target=(1.0, 0.3, 0.0))
    assert choose_culling([_box(extents=(2, 2, 2))], inside, 0.01) == ("front",)
    # A room (wound inward, its normals face the camera): the usual back faces.
    assert choose_culling([_box(extents=(2, 2, 2), inward=True)], inside, 0.01) == ("back",)
    # Seen from outside, an inward box shows its back faces: the front faces go.
    assert choose_culling([_box(inward=True)], _paths([3, 0, 0]), 0.01) == ("front",)


def test_open_meshes_cameras_on_both_sides_and_near_planes_that_cut_the_surface_stay_two_sided():
    quad = trimesh.Trimesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    assert choose_culling([quad], _paths([0.3, 0.2, 2.0]), 0.01) == ("none",)
    box = _box(extents=(2, 2, 2))
    both = _paths([0.1, 0.0, 0.0], [3.0, 0.0, 0.0], target=(0.0, 0.5, 0.0))
    assert choose_culling([box], both, 0.01) == ("none",)
    # 5 mm from the wall with a 1 cm near plane: the near plane may cut the wall.
    assert choose_culling([box], _paths([1.005, 0.0, 0.0], target=(3.0, 0.0, 0.0)), 0.01) == ("none",)
    assert choose_culling([box], _paths([1.05, 0.0, 0.0], target=(3.0, 0.0, 0.0)), 0.01) == ("back",)
    # Per mesh: one scene, three answers.
    assert choose_culling([box, quad, _box(extents=(9, 9, 9), inward=True)], _paths([3, 0.5, 1]), 0.01) == (
        "back", "none", "back")


def _open_bottom_box() -> trimesh.Trimesh:
    """A unit box without its two bottom triangles (z = -0.5): an open surface, its hole facing down."""
    box = _box()
    bottom = np.all(np.isclose(box.triangles[:, :, 2], -0.5), axis=1)
    assert bottom.sum() == 2
    return trimesh.Trimesh(box.vertices, box.faces[~bottom], process=False)


def test_an_open_mesh_whose_holes_no_camera_faces_is_culled_as_its_capped_surface():
    from pipeline.render.culling import capped_surface

    cup = _open_bottom_box()
    vertices, faces, caps = capped_surface(cup.vertices, cup.faces)
    assert len(faces) == 10 and len(caps) == 4                   # a fan from the hole's centroid
    assert closed_orientation(vertices, np.concatenate([faces, caps])) == 1
    above = _paths([2.5, 0.5, 1.5], [-2.0, -2.0, 1.0], [0.3, 2.5, 0.8])
    assert choose_culling([cup], above, 0.01) == ("back",)
    # A camera below looks into the hole, where the inside (back faces) shows: two-sided.
    assert choose_culling([cup], _paths([0.2, 0.1, -2.0]), 0.01) == ("none",)
    # Level with the hole's plane the cap is seen edge-on: not trusted.
    assert choose_culling([cup], _paths([3.0, 0.0, -0.5]), 0.01) == ("none",)


def test_culled_sides_and_the_manifest_record_round_trip():
    record = culling_record(("back", "none", "front"))
    assert record == {"back_faces": "per_mesh", "culled_faces": ["back", "none", "front"]}
    assert culling_record(("none", "none"))["back_faces"] == "drawn"
    assert culling_record(("back", "back"))["back_faces"] == "culled"
    assert recorded_culling(record, 3) == ("back", "none", "front")
    # Manifests written before per-mesh culling: every mesh as back_faces says.
    assert recorded_culling({"back_faces": "culled"}, 2) == ("back", "back")
    assert recorded_culling({"back_faces": "drawn"}, 2) == ("none", "none")
    with pytest.raises(ValueError, match="culled_faces"):
        recorded_culling(record, 2)
    np.testing.assert_array_equal(culled_sides(("back", "none", "front"), np.array([1, 1, 2, 3, 3])),
                                  [1, 1, 0, -1, -1])


# ----------------------------------------------------------------------------- rendering

ROOM_SCENE = """\
meshes:
  - {path: room.ply, name: room}
  - {path: crate.ply, name: crate}
  - {path: panel.ply, name: panel}
camera: {width: 96, height: 72, fx: 80, fy: 80, cx: 47.5, cy: 35.5}
trajectory:
  type: orbit
  frames: 4
  center: [0, 0, 0.3]
  radius: 1.4
  height: 0.6
lights:
  - {type: directional, frame: camera, direction: [0, 0, 1], intensity: 2.0}
"""


def _write_room(folder) -> None:
    """An inward-wound room box, a closed crate inside it and an open panel (no camera inside either)."""
    _box(extents=(5, 5, 3), centre=(0, 0, 1.0), inward=True).export(folder / "room.ply")
    _split_per_face(_box(extents=(0.5, 0.4, 0.6), centre=(0.1, 0.0, 0.3))).export(folder / "crate.ply")
    trimesh.Trimesh([[-0.8, 0.6, 0.0], [-0.2, 0.6, 0.0], [-0.2, 0.6, 0.8], [-0.8, 0.6, 0.8]],
                    [[0, 1, 2], [0, 2, 3]], process=False).export(folder / "panel.ply")


@pytest.mark.render
def test_exact_culling_renders_the_two_sided_depth_and_colour_and_front_culling_is_the_inside(tmp_path):
    """The culling chosen changes no pixel of the two-sided render, in a room with a closed crate and an
    open panel and for an open-bottomed box seen from above; culling the wrong side shows."""
    from pipeline.render.renderer import Renderer, camera_paths
    from pipeline.scene import Scene, load_scene, trajectory_from_spec

    _write_room(tmp_path)
    (tmp_path / "scene.yaml").write_text(ROOM_SCENE)
    scene = load_scene(tmp_path / "scene.yaml")
    poses = trajectory_from_spec(scene.trajectory).T_world_cam
    modes = choose_culling(scene.world_meshes(), camera_paths(scene.camera, None, poses), 0.01)
    assert modes == ("back", "back", "none")
    cup = Scene.from_meshes([_open_bottom_box()], INTR)
    above = [look_at([2.0, 0.4, 1.2], [0, 0, 0]), look_at([-1.5, -1.5, 0.2], [0, 0, -0.2])]
    assert choose_culling(cup.world_meshes(), camera_paths(INTR, None, np.stack(above)), 0.01) == ("back",)
    with Renderer(cup) as two_sided, Renderer(cup, culling=("back",)) as culled:
        for T in above:
            a, b = two_sided.render(T), culled.render(T)
            assert (a.depth > 0).mean() > 0.05
            np.testing.assert_array_equal(b.depth, a.depth)
            np.testing.assert_array_equal(b.color, a.color)
    with Renderer(scene, segmentation=True) as two_sided, \
            Renderer(scene, segmentation=True, culling=modes) as culled, \
            Renderer(scene, culling=("front", "back", "none")) as wrong:
        for T in poses:
            a, b = two_sided.render(T), culled.render(T)
            assert (a.depth > 0).all()                                    # inside the room
            np.testing.assert_array_equal(b.depth, a.depth)
            np.testing.assert_array_equal(b.color, a.color)
            np.testing.assert_array_equal(b.instance, a.instance)
            np.testing.assert_array_equal(culled.render_depth(T), two_sided.render_depth(T))
            # Culling the room's visible side (its front, from inside) removes it in every pass.
            assert (wrong.render_depth(T)[a.instance == 1] == 0).all()
            assert (wrong.render(T).depth[a.instance == 1] == 0).all()


@pytest.mark.render
def test_the_render_job_records_the_culling_per_mesh_and_compare_follows_the_record(tmp_path):
    from pipeline.compare.check import compare_sequence
    from pipeline.formats.sequence import read_sequence
    from pipeline.render.job import render_sequence

    _write_room(tmp_path)
    (tmp_path / "scene.yaml").write_text(ROOM_SCENE)
    seq = read_sequence(render_sequence(tmp_path / "scene.yaml", tmp_path / "seq", video=False))
    assert seq.manifest["renderer"]["back_faces"] == "per_mesh"
    assert seq.manifest["renderer"]["culled_faces"] == ["back", "back", "none"]
    report = compare_sequence(seq.root, pictures=0, write=False)
    assert report.agrees, report.reasons
    assert report.settings.back_faces == "per_mesh"
    # Exact culling: no analytic hit is on a culled side.
    assert sum(f.figures.back_face_pixels for f in report.frames) == 0
    # The record decides: the crate recorded as culled from the front leaves out its visible pixels.
    relabelled = tmp_path / "relabelled"
    shutil.copytree(seq.root, relabelled)
    manifest = json.loads((relabelled / "manifest.json").read_text())
    manifest["renderer"]["culled_faces"] = ["back", "front", "none"]
    (relabelled / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    report = compare_sequence(relabelled, pictures=0, write=False)
    assert sum(f.figures.back_face_pixels for f in report.frames) > 50
