"""World versions and the world's constants as config fields."""

from __future__ import annotations

import dataclasses

import pytest

from graspsrl.collect import WorldConfig, world_config
from graspsrl.collect.config import COLLISIONS, V1, V2, V3, V4, WORLD_VERSIONS, world_from_file
from graspsrl.config import from_dict, replace, to_dict
from graspsrl.errors import ConfigError, DatasetError

WORLD_FIELDS = ("table_level", "stroke", "pad_width", "pad_spinning_friction",
                "finger_friction", "gripper_force", "object_scale", "object_selection",
                "drop_mode", "drop_margin", "num_objects", "target_min_pixels",
                "object_collision")  # fmt: skip


def test_every_world_constant_is_a_documented_field():
    names = {f.name for f in dataclasses.fields(WorldConfig)}
    assert set(WORLD_FIELDS) <= names
    from pathlib import Path

    source = Path(WorldConfig.__module__.replace(".", "/") + ".py").read_text()
    for name in WORLD_FIELDS:  # each field's docstring names its unit or its choices
        doc = source.split(f"    {name}:")[1].split('"""')[1]
        units = ("[m]", "[N]", "[count]", "[px]", "dimensionless", "``")
        assert any(u in doc for u in units), name


def test_named_versions():
    assert set(WORLD_VERSIONS) == {"v4", "v3", "v2", "v1", "legacy"}
    assert world_config("tiny").world_version == "v4"
    v1 = world_config("cpu", version="v1")
    assert (v1.gripper_force, v1.finger_friction, v1.table_level, v1.num_objects) == (
        8.0, 0.4, 0.035, 20)  # fmt: skip
    legacy = world_config("cpu", legacy=True)
    assert legacy.world_version == "legacy" and legacy.solver_iterations == 50
    assert legacy.renderer == "tiny" and legacy.gripper_force == V1["gripper_force"]
    v4 = world_config("paper")
    assert all(getattr(v4, k) == v for k, v in V4.items())
    assert v4.num_objects == 55 and v4.stroke == 0.115 and v4.object_collision == "hull"
    # v4 is v3 with an 11.5 cm stroke (the calibration's row mu1.5-stroke11.5-scale0.9-n55-hull)
    assert {k: v for k, v in V4.items() if V3[k] != v} == {"stroke": 0.115}
    v3 = world_config("paper", version="v3")
    assert all(getattr(v3, k) == v for k, v in V3.items())
    assert v3.world_version == "v3" and v3.stroke == 0.11 and v3.finger_friction == 1.5
    v2 = world_config("paper", version="v2")
    assert all(getattr(v2, k) == v for k, v in V2.items()) and v2.object_collision == "mesh"
    # the dataclass's own defaults are the default version's
    assert all(getattr(WorldConfig(), k) == v for k, v in V4.items())
    with pytest.raises(ConfigError, match="unknown world version 'v9'"):
        world_config("tiny", version="v9")


def test_a_stored_world_without_a_version_reads_as_v1():
    stored = to_dict(world_config("tiny", version="v1"))
    for key in ("world_version", *WORLD_FIELDS):
        stored.pop(key, None)  # what a dataset or run of the old world stored
    stored["num_objects"] = 20
    world = from_dict(WorldConfig, stored)
    assert world.world_version == "v1" and world.table_level == 0.035
    assert world.gripper_force == 8.0 and world.width == 128
    # Nested in a collect config (a dataset's root attrs), the same.
    from graspsrl.collect.collector import CollectConfig

    cfg = from_dict(CollectConfig, {"episodes": 3, "world": stored})
    assert cfg.world.world_version == "v1" and cfg.world.finger_friction == 0.4
    # A stored v2 world round-trips.
    assert from_dict(WorldConfig, to_dict(world_config("cpu"))) == world_config("cpu")


def test_a_version_key_in_overrides_selects_that_world(tmp_path):
    tiny = world_config("tiny")
    v1 = replace(tiny, {"world_version": "v1", "gripper_force": 12})
    assert v1.world_version == "v1" and v1.table_level == 0.035 and v1.gripper_force == 12
    assert v1.width == 128  # the preset's render settings stay
    f = tmp_path / "w.yaml"
    f.write_text("world:\n  world_version: v1\n")
    assert world_from_file("tiny", f) == world_config("tiny", version="v1")
    with pytest.raises(ConfigError, match="unknown world_version"):
        replace(tiny, {"world_version": "v7"})
    for bad, match in (({"finger_friction": 2.0}, "finger_friction"),
                       ({"drop_mode": "thrown"}, "drop_mode"),
                       ({"stroke": 0.5}, "stroke"),
                       ({"object_selection": "some"}, "object_selection")):  # fmt: skip
        with pytest.raises(ConfigError, match=match):
            replace(tiny, bad)


def test_prefill_from_another_world_version_is_refused():
    from graspsrl.rl.agent.prefill import check_world

    old = to_dict(world_config("tiny", version="v1"))
    old.pop("world_version")
    with pytest.raises(DatasetError, match="collected in world v1, the run's world is v4"):
        check_world(old, world_config("tiny"), "DS", format_version=(1, 2))
    check_world(old, world_config("tiny", version="v1"), "DS", format_version=(1, 2))
    with pytest.raises(DatasetError, match="world legacy"):
        check_world(old, world_config("tiny"), "DS", format_version=(1, 0))


def test_fits_selection_keeps_the_split_seeded():
    from graspsrl.collect import world

    fits = world.object_split(0, selection="fits", scale=0.7, stroke=0.085)
    again = world.object_split(0, selection="fits", scale=0.7, stroke=0.085)
    assert fits == again and len(fits["train"]) == 200 and len(fits["test"]) == 100
    assert not set(fits["train"]) & set(fits["test"])
    shapes = world.object_shapes()
    for name in fits["train"] + fits["test"]:
        assert world.fits_stroke(shapes[int(name.split("/")[1])], 0.7, 0.085)
    with pytest.raises(ConfigError, match="fewer than"):
        world.object_split(0, selection="fits", scale=1.0, stroke=0.085)


def test_elongated_selection_keeps_shapes_that_fit_at_some_yaws_only():
    from graspsrl.collect import world

    split = world.object_split(0, selection="elongated", scale=0.7, stroke=0.085)
    assert split == world.object_split(0, selection="elongated", scale=0.7, stroke=0.085)
    assert len(split["train"]) == 200 and len(split["test"]) == 100
    shapes = world.object_shapes()
    for name in split["train"] + split["test"]:
        shape = shapes[int(name.split("/")[1])]
        assert float(shape["narrow"]) * 0.7 + 0.02 <= 0.085 < float(shape["wide"]) * 0.7
        assert world.fits_stroke(shape, 0.7, 0.085)
    with pytest.raises(ConfigError, match="object_selection elongated keeps"):
        world.object_split(0, selection="elongated", scale=1.0, stroke=0.085)


def test_drop_margin_sets_how_close_to_the_walls_the_pile_is_dropped():
    import numpy as np
    import pybullet as p

    from graspsrl.collect import world
    from graspsrl.collect.config import WorldConfig

    assert world.drop_half_extent(0.06) == pytest.approx(0.16)  # v2: the middle 32 cm
    with pytest.raises(ConfigError, match="drop_margin must be in"):
        WorldConfig(drop_margin=0.2)
    names = world.object_split(0)["train"][:12]
    spread = {}
    for margin in (0.0, 0.15):
        client = p.connect(p.DIRECT)
        try:
            p.setGravity(0, 0, -9.81, physicsClientId=client)
            p.loadURDF(str(world.ASSETS / world.BIN_URDF), useFixedBase=True,
                       physicsClientId=client)  # fmt: skip
            rng = np.random.default_rng(3)
            ids = world.spawn_objects(client, names, rng, 0.8, "tumbled", margin)
            xy = np.array([p.getBasePositionAndOrientation(i, physicsClientId=client)[0][:2]
                           for i in ids])  # fmt: skip
            spread[margin] = float(np.abs(xy - np.asarray(world.BIN_CENTER)).max(axis=1).mean())
        finally:
            p.disconnect(client)
    # drops over the whole inside land farther out, on average, than drops over its middle 14 cm
    assert spread[0.0] > spread[0.15] + 0.03, spread


def test_hull_objects_collide_as_the_meshs_hull_and_look_as_shipped():
    """``object_collision: hull``: the collision shape's vertices are the shipped mesh's hull
    vertices (the same convex shape, so the same box), the visual is the shipped mesh."""
    import numpy as np
    import pybullet as p

    from graspsrl.collect import world

    assert world.COLLISIONS == COLLISIONS
    client = p.connect(p.DIRECT)
    try:
        for index in (0, 50, 777):
            name = f"random_urdfs/{index:03d}/{index:03d}.urdf"
            mesh = p.loadURDF(world.object_path(name, "mesh"), physicsClientId=client)
            hull = p.loadURDF(world.object_path(name, "hull"), physicsClientId=client)
            vm, vh = world.body_vertices(client, mesh), world.body_vertices(client, hull)
            kept = len(world.object_hulls()[f"{index:03d}"])  # (pybullet welds a near pair)
            assert 0.95 * kept <= len(vh) <= kept < len(vm)
            # every hull vertex is a vertex of the mesh, and the two span the same box, to
            # the ~15 µm that Bullet's hull computer rounds them by
            dist = np.abs(vh[:, None, :] - vm[None, :, :]).max(axis=2).min(axis=1)
            assert dist.max() < 5e-5
            np.testing.assert_allclose(vh.min(0), vm.min(0), atol=5e-5)
            np.testing.assert_allclose(vh.max(0), vm.max(0), atol=5e-5)
            visual = p.getVisualShapeData(hull, physicsClientId=client)[0][4].decode()
            assert visual.endswith(f"random_urdfs/{index:03d}/{index:03d}.obj")
            mass = p.getDynamicsInfo(hull, -1, physicsClientId=client)[0]
            assert mass == p.getDynamicsInfo(mesh, -1, physicsClientId=client)[0] == 0.1
        # a shape without a finite mesh keeps its shipped URDF
        assert "168" not in world.object_hulls()
        assert world.object_path("random_urdfs/168/168.urdf", "hull").endswith("168/168.urdf")
    finally:
        p.disconnect(client)
    with pytest.raises(ConfigError, match="object_collision must be one of mesh, hull"):
        replace(world_config("tiny"), {"object_collision": "boxes"})


def test_the_hull_table_is_the_meshes_hulls():
    from pathlib import Path

    import pybullet_data
    from scipy.spatial import ConvexHull  # the stats extra, in the README's install

    from graspsrl.collect import world

    for index in (3, 404, 999):
        v = world._obj_vertices(
            Path(pybullet_data.getDataPath()) / f"random_urdfs/{index:03d}/{index:03d}.obj"
        )
        expect = sorted(int(k) for k in ConvexHull(v).vertices)
        assert world.object_hulls()[f"{index:03d}"] == expect
