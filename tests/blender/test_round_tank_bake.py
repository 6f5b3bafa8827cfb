"""A round tank in Blender: a cylinder mesh, the Tank Shape choice, fish kept inside."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import scenes  # noqa: E402

RADIUS, HEIGHT = 0.3, 0.2


def cylinder_tank(scene=None, k=32, radius=RADIUS, height=HEIGHT, cap_centres=False):
    """An upright cylinder mesh of k sides around the origin, bottom on z = 0."""
    a = np.linspace(0, 2 * math.pi, k, endpoint=False)
    ring = [(radius * math.cos(t), radius * math.sin(t)) for t in a]
    verts = [(x, y, z) for z in (0.0, height) for x, y in ring]
    faces = [(i, (i + 1) % k, k + (i + 1) % k, k + i) for i in range(k)]
    if cap_centres:  # triangle-fan caps: a vertex on the axis at each end
        verts += [(0.0, 0.0, 0.0), (0.0, 0.0, height)]
        faces += [(i, (i + 1) % k, 2 * k) for i in range(k)]
        faces += [(k + i, k + (i + 1) % k, 2 * k + 1) for i in range(k)]
    else:
        faces += [tuple(range(k))[::-1], tuple(range(k, 2 * k))]
    me = bpy.data.meshes.new("RoundTankMesh")
    me.from_pydata(verts, [], faces)
    obj = scenes.link(bpy.data.objects.new("RoundTank", me))
    (scene or bpy.context.scene).lifefish.tank = obj
    bpy.context.view_layer.update()
    return obj


@pytest.mark.parametrize("caps", [False, True])
def test_auto_shape_reads_a_cylinder_mesh_as_a_cylinder_and_a_box_as_a_box(lf, caps):
    scene = bpy.context.scene
    assert scene.lifefish.tank_shape == "AUTO"
    cylinder_tank(cap_centres=caps)
    tank = lf.world.tank_of(scene, 1.0)
    assert tank.shape == "cylinder" and tank.radius == pytest.approx(RADIUS)
    assert tank.size[2] == pytest.approx(HEIGHT)
    np.testing.assert_allclose(tank.matrix[:3, 3], [0, 0, HEIGHT / 2], atol=1e-9)
    scene.lifefish.tank_shape = "BOX"
    assert lf.world.tank_of(scene, 1.0).shape == "box"
    scenes.tank()  # the box test tank, Auto: still a box
    scene.lifefish.tank_shape = "AUTO"
    assert lf.world.tank_of(scene, 1.0).shape == "box"
    scene.lifefish.tank_shape = "CYLINDER"  # a box's bounds as a cylinder: x != y
    with pytest.raises(lf.errors.BakeError, match="equal x and y"):
        lf.world.tank_of(scene, 1.0)


def test_a_squashed_cylinder_is_a_box_on_auto_and_refused_as_a_cylinder(lf):
    scene = bpy.context.scene
    obj = cylinder_tank()
    obj.scale = (1.0, 0.5, 1.0)  # an oval: not a cylinder once scaled
    bpy.context.view_layer.update()
    assert lf.world.tank_of(scene, 1.0).shape == "box"
    scene.lifefish.tank_shape = "CYLINDER"
    with pytest.raises(lf.errors.BakeError, match="RoundTank.*equal x and y"):
        lf.world.tank_of(scene, 1.0)
    obj.scale = (2.0, 2.0, 1.0)  # scaled equally: a cylinder of twice the radius
    bpy.context.view_layer.update()
    scene.lifefish.tank_shape = "AUTO"
    assert lf.world.tank_of(scene, 1.0).radius == pytest.approx(2 * RADIUS)


def test_fish_baked_in_a_round_tank_stay_inside_it(lf):
    scene = bpy.context.scene
    scenes.short_range(end=24 * 20)
    cylinder_tank()
    rng = np.random.default_rng(2)
    fish = []
    for i in range(6):
        r, t = 0.2 * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        o = scenes.empty_fish(f"F{i}", location=(r * math.cos(t), r * math.sin(t), 0.1))
        o.rotation_euler = (0, 0, rng.uniform(-math.pi, math.pi))
        o.lifefish.seed = i
        scenes.load_preset(lf, o, "sapphire_devil")
        fish.append(o)
    bpy.context.view_layer.update()
    lf.bake.bake(scene)
    reach = 0.0
    for f in range(scene.frame_start, scene.frame_end + 1, 4):
        scene.frame_set(f)
        for o in fish:
            x, y, z = o.matrix_world.translation
            reach = max(reach, math.hypot(x, y))
            assert math.hypot(x, y) <= RADIUS + 1e-6 and -1e-6 <= z <= HEIGHT + 1e-6
    assert reach > RADIUS / 2  # they swam about the tank


def test_a_fish_in_the_bounds_corner_is_outside_a_round_tank(lf):
    scene = bpy.context.scene
    scenes.short_range(end=24)
    cylinder_tank()
    o = scenes.empty_fish("Corner", location=(0.27, 0.27, 0.1))  # in the box, not the disc
    scenes.load_preset(lf, o, "sapphire_devil")
    bpy.context.view_layer.update()
    with pytest.raises(lf.errors.BakeError, match="outside the tank"):
        lf.bake.plan(scene, [o])
    scene.lifefish.tank_shape = "BOX"
    assert lf.bake.plan(scene, [o]).tank.shape == "box"
