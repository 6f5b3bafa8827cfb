"""Build the LifeFish sample aquarium scene from nothing with bpy.

Usage: python sample_blend/build_aquarium.py [--out PATH]
Works with the PyPI bpy modules 4.2 to 5.0 (headless, no Blender binary). Save the
shipped file with the oldest supported line (4.2 LTS), so every claimed version opens it:
``.venv-bpy4223/bin/python sample_blend/build_aquarium.py``.
"""

import argparse
import itertools
import math
import os
import random
import sys

import bpy  # isort: skip  (bpy must load before bmesh/mathutils)
import bmesh
from mathutils import Matrix, Vector, noise

HERE = os.path.dirname(os.path.abspath(__file__))
REPO_ROOT = os.path.dirname(HERE)
DEFAULT_OUT = os.path.join(HERE, "aquarium.blend")

TANK_DIMS = (0.90, 0.45, 0.45)
TANK_CENTER = (0.0, 0.0, 0.225)
WATER_LEVEL = 0.42
GLASS_T = 0.006
SAND_Z = 0.006
# What camera rays see on the glass and the water's faces besides what lies behind
# (camera_clear): a glow of the room's light, weighted by the surface's Fresnel factor.
# The demo clip's shot (lens mm, location, tilt in degrees): half the tank, from below
# the water line, its top edge level so no ray meets the water's surface from below
# (a mirrored school), the sand and the rocks' tops along its bottom edge.
CLOSE_CAMERA, CLOSE_SHOT = "CloseCamera", (60.0, (-0.05, -0.9, 0.36), 80.4)
GLASS_VEIL, WATER_VEIL = (0.08, 0.1, 0.12), (0.05, 0.08, 0.1)
SEED = 11
RESOLUTION = (640, 360)
FISH_COUNT = 12
FISH_NAME = "SapphireDevil"
SPINE = ("head", "spine.001", "spine.002", "spine.003", "caudal_fin")
PECTORALS = ("pectoral_fin.L", "pectoral_fin.R")
BONES = SPINE + PECTORALS

# Fish body plan (metres, +X = head). Shifted to the centre of mass later.
SNOUT_X, PED_X, TAIL_X = 0.030, -0.025, -0.040
BODY_H, PED_H, BODY_W, PED_W = 0.0135, 0.0035, 0.0055, 0.0013
JOINTS = (SNOUT_X, 0.012, -0.002, -0.014, -0.024, TAIL_X)
RINGS, RING_VERTS = 22, 16
# The species' colour range: each fish's body and tail shift their hue by up to
# +-HUE_RANGE of the colour wheel and scale their value by 1 +- VALUE_RANGE, drawn from
# the fish's Object Info > Random (its own per object: Add School copies differ too).
HUE_RANGE, VALUE_RANGE = 0.03, 0.2
TINT_NODE = "LifeFish Tint"  # the Hue/Saturation/Value node each fish's random drives


# --------------------------------------------------------------- helpers
def collection(name, parent=None):
    """Create a collection linked under parent (default: scene root)."""
    coll = bpy.data.collections.new(name)
    (parent or bpy.context.scene.collection).children.link(coll)
    return coll


def mesh_object(name, bm, coll, mats=()):
    """Turn a bmesh into a new mesh object linked to coll."""
    me = bpy.data.meshes.new(name)
    bm.to_mesh(me)
    bm.free()
    for mat in mats:
        me.materials.append(mat)
    obj = bpy.data.objects.new(name, me)
    coll.objects.link(obj)
    return obj


def box_bmesh(dims, center=(0.0, 0.0, 0.0), bm=None):
    """Add an axis aligned box (dims = full size) to a bmesh."""
    bm = bm or bmesh.new()
    mat = Matrix.Translation(center) @ Matrix.Diagonal((*dims, 1.0))
    bmesh.ops.create_cube(bm, size=1.0, matrix=mat)
    return bm


def principled(name, color, **inputs):
    """Principled BSDF material; inputs are socket names with spaces as _."""
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:  # bpy < 5.0
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    for key, value in inputs.items():
        bsdf.inputs[key.replace("_", " ")].default_value = value
    mat.diffuse_color = (*color, 1.0)
    return mat


def shadow_transparent(mat):
    """Let shadow rays pass a refractive material (cheap, no caustics)."""
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    out = nodes["Material Output"]
    bsdf = nodes["Principled BSDF"]
    path = nodes.new("ShaderNodeLightPath")
    clear = nodes.new("ShaderNodeBsdfTransparent")
    mix = nodes.new("ShaderNodeMixShader")
    links.new(path.outputs["Is Shadow Ray"], mix.inputs["Fac"])
    links.new(bsdf.outputs["BSDF"], mix.inputs[1])
    links.new(clear.outputs["BSDF"], mix.inputs[2])
    links.new(mix.outputs["Shader"], out.inputs["Surface"])
    # EEVEE has no cheap refraction: give it its own output, a tinted see-through
    # surface with a faint gloss, so the fish behind the glass stay visible.
    out.target = "CYCLES"
    eevee_out = nodes.new("ShaderNodeOutputMaterial")
    eevee_out.target = "EEVEE"
    tint = nodes.new("ShaderNodeBsdfTransparent")
    tint.inputs["Color"].default_value = bsdf.inputs["Base Color"].default_value
    gloss = nodes.new("ShaderNodeBsdfGlossy")
    gloss.inputs["Roughness"].default_value = 0.05
    veil = nodes.new("ShaderNodeMixShader")
    veil.inputs["Fac"].default_value = 0.08
    links.new(tint.outputs["BSDF"], veil.inputs[1])
    links.new(gloss.outputs["BSDF"], veil.inputs[2])
    links.new(veil.outputs["Shader"], eevee_out.inputs["Surface"])
    if hasattr(mat, "surface_render_method"):
        mat.surface_render_method = "BLENDED"
    return mat


def camera_clear(mat, veil):
    """Let camera rays pass the material straight on (Cycles), tinted by its base colour
    and veiled by a Fresnel-weighted glow of ``veil`` (the room light it would reflect).

    The first surface a camera ray meets is then the fish or the sand, not the glass: a
    1-sample clip denoises on clean albedo and normal guides, and the glass shows no
    reflected (ghost) school. Other rays still refract and reflect as before.
    """
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    out = next(n for n in nodes if n.type == "OUTPUT_MATERIAL" and n.target == "CYCLES")
    shaded = out.inputs["Surface"].links[0].from_socket
    bsdf = nodes["Principled BSDF"]
    path = nodes.new("ShaderNodeLightPath")
    clear = nodes.new("ShaderNodeBsdfTransparent")
    clear.inputs["Color"].default_value = bsdf.inputs["Base Color"].default_value
    fresnel = nodes.new("ShaderNodeFresnel")
    fresnel.inputs["IOR"].default_value = bsdf.inputs["IOR"].default_value
    glow = nodes.new("ShaderNodeEmission")
    glow.inputs["Color"].default_value = (*veil, 1.0)
    links.new(fresnel.outputs["Fac"], glow.inputs["Strength"])
    add = nodes.new("ShaderNodeAddShader")
    links.new(clear.outputs["BSDF"], add.inputs[0])
    links.new(glow.outputs["Emission"], add.inputs[1])
    mix = nodes.new("ShaderNodeMixShader")
    links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    links.new(shaded, mix.inputs[1])
    links.new(add.outputs["Shader"], mix.inputs[2])
    links.new(mix.outputs["Shader"], out.inputs["Surface"])
    return mat


def bump_noise(mat, scale, strength):
    """Add a noise-texture bump to a principled material."""
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    tex = nodes.new("ShaderNodeTexNoise")
    tex.inputs["Scale"].default_value = scale
    bump = nodes.new("ShaderNodeBump")
    bump.inputs["Strength"].default_value = strength
    links.new(tex.outputs["Fac"], bump.inputs["Height"])
    links.new(bump.outputs["Normal"], nodes["Principled BSDF"].inputs["Normal"])
    return mat


def tail_gradient(mat, tail_color, start, end):
    """Blend the base colour to tail_color towards the tail (-X)."""
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    coords = nodes.new("ShaderNodeTexCoord")
    sep = nodes.new("ShaderNodeSeparateXYZ")
    ramp = nodes.new("ShaderNodeValToRGB")
    elems = ramp.color_ramp.elements
    elems[0].position, elems[0].color = start, (*tail_color, 1.0)
    bsdf = nodes["Principled BSDF"]
    elems[1].position = end
    elems[1].color = bsdf.inputs["Base Color"].default_value
    links.new(coords.outputs["Generated"], sep.inputs["Vector"])
    links.new(sep.outputs["X"], ramp.inputs["Fac"])
    links.new(ramp.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def random_tint(mat, hue_range=HUE_RANGE, value_range=VALUE_RANGE):
    """Vary the base colour per object: Object Info > Random drives a Hue/Saturation/
    Value node's hue (0.5 +- hue_range) and, through fract(7 x Random) so the two are
    not tied, its value (1 +- value_range)."""
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf = nodes["Principled BSDF"]
    base = bsdf.inputs["Base Color"]
    info = nodes.new("ShaderNodeObjectInfo")
    hsv = nodes.new("ShaderNodeHueSaturation")
    hsv.name = hsv.label = TINT_NODE
    hsv.inputs["Saturation"].default_value = 1.0
    hsv.inputs["Fac"].default_value = 1.0
    if base.is_linked:
        links.new(base.links[0].from_socket, hsv.inputs["Color"])
    else:
        hsv.inputs["Color"].default_value = base.default_value
    spread = nodes.new("ShaderNodeMath")
    spread.operation, spread.inputs[1].default_value = "MULTIPLY", 7.0
    fract = nodes.new("ShaderNodeMath")
    fract.operation = "FRACT"
    links.new(info.outputs["Random"], spread.inputs[0])
    links.new(spread.outputs["Value"], fract.inputs[0])
    for source, socket, centre, half in ((info.outputs["Random"], "Hue", 0.5, hue_range),
                                         (fract.outputs["Value"], "Value", 1.0,
                                          value_range)):
        remap = nodes.new("ShaderNodeMapRange")
        remap.inputs["To Min"].default_value = centre - half
        remap.inputs["To Max"].default_value = centre + half
        links.new(source, remap.inputs["Value"])
        links.new(remap.outputs["Result"], hsv.inputs[socket])
    links.new(hsv.outputs["Color"], base)
    return mat


# ------------------------------------------------------------ tank/decor
def tank_bounds():
    """Return (min, max) corners of the water volume."""
    lo = Vector(TANK_CENTER) - Vector(TANK_DIMS) / 2
    return lo, lo + Vector(TANK_DIMS)


def build_tank(coll):
    """Tank (logical water volume), glass walls, water and a stand."""
    glass = shadow_transparent(
        principled("Glass", (0.93, 1.0, 0.97), Roughness=0.0, IOR=1.5, Transmission_Weight=1.0)
    )
    water = shadow_transparent(
        principled("Water", (0.78, 0.92, 0.95), Roughness=0.02, IOR=1.33, Transmission_Weight=1.0)
    )
    camera_clear(water, WATER_VEIL)
    tank = mesh_object("Tank", box_bmesh(TANK_DIMS), coll, [glass])
    tank.location = TANK_CENTER
    tank.display_type = "WIRE"
    tank.hide_render = True
    build_glass(coll, glass)
    w_dims = (TANK_DIMS[0] - 0.002, TANK_DIMS[1] - 0.002, WATER_LEVEL)
    water_obj = mesh_object("Water", box_bmesh(w_dims, (0, 0, WATER_LEVEL / 2)), coll, [water])
    water_obj.visible_shadow = False  # it lets shadow rays pass anyway: skip its shader
    dark = principled("BlackTrim", (0.02, 0.02, 0.022), Roughness=0.35)
    outer = Vector(TANK_DIMS) + Vector((2, 2, 0)) * (GLASS_T + 0.002)
    stand = box_bmesh((outer.x + 0.02, outer.y + 0.02, 0.3), (0, 0, -0.15 - GLASS_T))
    for dy in (-1, 1):
        box_bmesh(
            (outer.x + 0.004, 0.012, 0.012), (0, dy * outer.y / 2, TANK_DIMS[2] + 0.004), stand
        )
    for dx in (-1, 1):
        box_bmesh(
            (0.012, outer.y + 0.004, 0.012), (dx * outer.x / 2, 0, TANK_DIMS[2] + 0.004), stand
        )
    mesh_object("Stand", stand, coll, [dark])
    back = principled("Backdrop", (0.01, 0.04, 0.09), Roughness=0.8)
    mesh_object(
        "Backdrop",
        box_bmesh((outer.x, 0.002, TANK_DIMS[2]), (0, outer.y / 2 + 0.003, TANK_CENTER[2])),
        coll,
        [back],
    )
    return tank


def build_glass(coll, mat):
    """Open-top glass box of GLASS_T panes just outside the water volume."""
    camera_clear(mat, GLASS_VEIL)
    gap = 0.001
    inner = Vector(TANK_DIMS) + Vector((2, 2, 0)) * gap
    bm = bmesh.new()
    t, h = GLASS_T, inner.z + 0.01
    ox, oy = inner.x / 2 + t / 2, inner.y / 2 + t / 2
    box_bmesh((inner.x + 2 * t, inner.y + 2 * t, t), (0, 0, -t / 2 - gap), bm)
    for dy in (-oy, oy):
        box_bmesh((inner.x + 2 * t, t, h), (0, dy, h / 2 - gap), bm)
    for dx in (-ox, ox):
        box_bmesh((t, inner.y, h), (dx, 0, h / 2 - gap), bm)
    glass = mesh_object("Glass", bm, coll, [mat])
    glass.visible_shadow = False  # it lets shadow rays pass anyway: skip its shader
    return glass


def build_sand(coll):
    """Gently displaced sand floor filling the tank bottom."""
    mat = bump_noise(principled("Sand", (0.36, 0.29, 0.19), Roughness=0.9), 300.0, 0.3)
    bm = bmesh.new()
    sx, sy = TANK_DIMS[0] / 2 - 0.0005, TANK_DIMS[1] / 2 - 0.0005
    bmesh.ops.create_grid(
        bm, x_segments=60, y_segments=30, size=1.0, matrix=Matrix.Diagonal((sx, sy, 1.0, 1.0))
    )
    for v in bm.verts:
        n = noise.noise(Vector((v.co.x * 9, v.co.y * 9, 0.5)))
        v.co.z = SAND_Z + 0.003 * n - 0.002 * (v.co.y / sy)
    for f in bm.faces:
        f.smooth = True
    return mesh_object("Sand", bm, coll, [mat])


def rock_bmesh(radius, squash, rng):
    """Low-poly displaced icosphere resting with its base at z=0."""
    bm = bmesh.new()
    bmesh.ops.create_icosphere(bm, subdivisions=2, radius=radius)
    off = Vector((rng.random(), rng.random(), rng.random())) * 100
    for v in bm.verts:
        n = noise.noise(v.co / radius * 0.9 + off)
        v.co *= 1.0 + 0.28 * n
        v.co = Vector((v.co.x * squash[0], v.co.y * squash[1], v.co.z * squash[2]))
    low = min(v.co.z for v in bm.verts)
    for v in bm.verts:
        v.co.z -= low
    return bm


def build_rocks(decor, obstacles, rng):
    """A few rocks on the sand, linked into Decor and Obstacles."""
    mat = bump_noise(principled("Rock", (0.12, 0.11, 0.1), Roughness=0.8), 60.0, 0.4)
    specs = [
        ((-0.31, 0.11), 0.055, (1.3, 1.0, 0.8)),
        ((-0.22, 0.14), 0.032, (1.1, 0.9, 0.9)),
        ((0.29, 0.12), 0.05, (1.2, 0.9, 1.0)),
        ((0.06, 0.15), 0.03, (1.4, 0.8, 0.6)),
        ((-0.05, -0.12), 0.02, (1.2, 1.0, 0.6)),
    ]
    rocks = []
    for i, ((x, y), r, squash) in enumerate(specs, 1):
        obj = mesh_object(f"Rock.{i:03d}", rock_bmesh(r, squash, rng), decor, [mat])
        obj.location = (x, y, SAND_Z - 0.004)
        obj.rotation_euler.z = rng.uniform(0, math.tau)
        obstacles.objects.link(obj)
        rocks.append(obj)
    return rocks


def build_food(coll):
    """Three small brownish pellets floating in the upper half."""
    mat = bump_noise(principled("FoodPellet", (0.36, 0.2, 0.08), Roughness=0.7), 800.0, 0.5)
    spots = [(-0.18, -0.05, 0.40), (0.06, 0.08, 0.36), (0.24, -0.10, 0.31)]
    pellets = []
    for i, loc in enumerate(spots, 1):
        bm = bmesh.new()
        bmesh.ops.create_uvsphere(bm, u_segments=8, v_segments=6, radius=0.003)
        for f in bm.faces:
            f.smooth = True
        obj = mesh_object(f"Food.{i:03d}", bm, coll, [mat])
        obj.location = loc
        pellets.append(obj)
    return pellets


# ------------------------------------------------------------------ fish
def profile(u):
    """Half height, half width and centre z of the body at u (0=ped, 1=snout)."""
    shape = (u**0.8 * (1 - u) ** 0.55) / 0.5337
    hh = PED_H * (1 - u) ** 2 + (BODY_H - PED_H * 0.17) * shape
    hw = PED_W * (1 - u) ** 2 + (BODY_W - PED_W * 0.17) * shape
    return hh, hw, 0.0012 * math.sin(math.pi * u) - 0.0008 * u


def body_x(u):
    """Body x for parameter u."""
    return PED_X + u * (SNOUT_X - PED_X)


def centre_of_mass():
    """Approximate centre of mass (x, z) of the body volume."""
    tot = sx = sz = 0.0
    for i in range(200):
        u = (i + 0.5) / 200
        hh, hw, zc = profile(u)
        tot += hh * hw
        sx += hh * hw * body_x(u)
        sz += hh * hw * zc
    return Vector((sx / tot, 0.0, sz / tot))


def spine_weights(x):
    """Blend weights over the spine bones by position along the body."""
    mids = [(a + b) / 2 for a, b in itertools.pairwise(JOINTS)]
    if x >= mids[0]:
        return {SPINE[0]: 1.0}
    if x <= mids[-1]:
        return {SPINE[-1]: 1.0}
    for i in range(len(mids) - 1):
        if mids[i + 1] <= x <= mids[i]:
            t = (mids[i] - x) / (mids[i] - mids[i + 1])
            return {SPINE[i]: 1.0 - t, SPINE[i + 1]: t}
    return {}


class FishBuilder:
    """Accumulates fish geometry in a bmesh with bone weights."""

    def __init__(self):
        self.bm = bmesh.new()
        self.deform = self.bm.verts.layers.deform.verify()

    def vert(self, co, weights=None):
        """New vertex; weights default to the spine blend at its x."""
        v = self.bm.verts.new(co)
        for name, w in (weights or spine_weights(co[0])).items():
            v[self.deform][BONES.index(name)] = w
        return v

    def face(self, verts, mat, smooth=False):
        """New face with material index."""
        f = self.bm.faces.new(verts)
        f.material_index, f.smooth = mat, smooth
        return f

    def grid(self, rows, mat, weights=None):
        """Quad strip between rows of points (a thin fin)."""
        vs = [[self.vert(p, weights) for p in row] for row in rows]
        for a, b in itertools.pairwise(vs):
            for j in range(len(a) - 1):
                self.face((a[j], a[j + 1], b[j + 1], b[j]), mat)


def build_body(fb):
    """Closed, laterally compressed body from ellipse rings."""
    rings = []
    for i in range(RINGS):
        u = math.sin(0.5 * math.pi * i / RINGS) * 0.985
        hh, hw, zc = profile(u)
        ring = []
        for k in range(RING_VERTS):
            a = math.tau * k / RING_VERTS
            ring.append(fb.vert((body_x(u), hw * math.cos(a), zc + hh * math.sin(a))))
        rings.append(ring)
    for a, b in itertools.pairwise(rings):
        for k in range(RING_VERTS):
            k1 = (k + 1) % RING_VERTS
            fb.face((a[k], b[k], b[k1], a[k1]), 0, True)
    tip = fb.vert((SNOUT_X, 0.0, profile(1.0)[2]))
    for k in range(RING_VERTS):
        fb.face((rings[-1][k], tip, rings[-1][(k + 1) % RING_VERTS]), 0, True)
    fb.face(list(reversed(rings[0])), 1, True)


def top_z(u, sign):
    """Body outline z (sign=+1 back, -1 belly) at parameter u."""
    hh, _, zc = profile(u)
    return zc + sign * (hh - 0.0004)


def build_fins(fb):
    """Caudal, dorsal, anal and both pectoral fins as thin meshes."""
    rows = []
    for w in (0.0, 0.33, 0.66, 1.0):
        row = []
        for j in range(9):
            v = j / 4 - 1
            trail_x = PED_X + (TAIL_X - PED_X) * (0.62 + 0.38 * abs(v) ** 1.3)
            rx, rz = PED_X + 0.001, PED_H * 0.95 * v
            row.append((rx + (trail_x - rx) * w, 0.0, rz + (0.0115 * v - rz) * w))
        rows.append(row)
    fb.grid(rows, 1)
    median_fin(fb, 0.80, 0.10, 1, 0.0025, 0.006, 0.007)
    median_fin(fb, 0.48, 0.10, -1, 0.003, 0.0045, 0.006)
    for side, bone in ((1, PECTORALS[0]), (-1, PECTORALS[1])):
        pectoral_fin(fb, side, bone)


def median_fin(fb, u0, u1, sign, h0, h1, sweep):
    """Dorsal (sign=+1) or anal (sign=-1) fin along the body outline."""
    rows = [[], [], []]
    for j in range(10):
        s = j / 9
        u = u0 + (u1 - u0) * s
        x, z = body_x(u), top_z(u, sign)
        h = h0 + (h1 - h0) * s**1.3
        back = sweep * (0.3 + 0.7 * s**2)
        for r, f in enumerate((0.0, 0.5, 1.0)):
            rows[r].append((x - back * f, 0.0, z + sign * h * f))
    fb.grid(rows, 0)


def pectoral_fin(fb, side, bone):
    """Small fan-shaped pectoral fin on one flank."""
    base = pectoral_base(side)
    rows = [[], [], []]
    for j in range(7):
        phi = math.radians(-60 + 75 * j / 6)
        root = base + Vector((0.0, 0.0, 0.0005 * (j - 3)))
        for r, f in enumerate((0.0, 0.5, 1.0)):
            rad = 0.009 * f * (1 - 0.35 * (abs(j - 3) / 3) ** 2)
            rows[r].append(
                (
                    root[0] - rad * math.cos(phi),
                    root[1] + side * rad * 0.45,
                    root[2] + rad * math.sin(phi),
                )
            )
    fb.grid(rows, 2, {bone: 1.0})


def pectoral_base(side):
    """Root of a pectoral fin on the flank."""
    u = 0.66
    hh, hw, zc = profile(u)
    return Vector((body_x(u), side * hw * 0.8, zc - hh * 0.3))


def build_eyes(fb):
    """Dark, slightly flattened eyes near the snout."""
    u = 0.87
    hh, hw, zc = profile(u)
    for side in (1, -1):
        centre = (body_x(u), side * hw * 0.72, zc + hh * 0.3)
        mat = Matrix.Translation(centre) @ Matrix.Diagonal((1, 0.6, 1, 1))
        res = bmesh.ops.create_icosphere(fb.bm, subdivisions=2, radius=0.0027, matrix=mat)
        for v in res["verts"]:
            v[fb.deform][0] = 1.0
            for f in v.link_faces:
                f.material_index, f.smooth = 3, True


def fish_materials():
    """Body (blue to yellow tail), tail fin, clear fin and eye materials; body and
    tail fin tinted per fish (``random_tint``)."""
    body = principled("SapphireBlue", (0.0, 0.1, 0.9), Metallic=0.2, Roughness=0.3)
    random_tint(tail_gradient(body, (1.0, 0.75, 0.02), 0.2, 0.3))
    tail = random_tint(principled("TailYellow", (1.0, 0.72, 0.02), Roughness=0.45))
    clear = principled("ClearFin", (0.1, 0.3, 1.0), Roughness=0.4, Alpha=0.55)
    if hasattr(clear, "surface_render_method"):
        clear.surface_render_method = "BLENDED"
    eye = principled("FishEye", (0.005, 0.005, 0.01), Roughness=0.1)
    return [body, tail, clear, eye]


def build_fish_mesh(coll, com):
    """Body mesh with fins, eyes and vertex groups, origin at com."""
    fb = FishBuilder()
    build_body(fb)
    build_fins(fb)
    build_eyes(fb)
    bmesh.ops.recalc_face_normals(fb.bm, faces=fb.bm.faces[:])
    bmesh.ops.translate(fb.bm, vec=-com, verts=fb.bm.verts[:])
    obj = mesh_object(FISH_NAME + ".Body", fb.bm, coll, fish_materials())
    for name in BONES:
        obj.vertex_groups.new(name=name)
    return obj


def build_armature(coll, com):
    """Armature with the spine chain and two pectoral fin bones."""
    arm = bpy.data.armatures.new(FISH_NAME)
    arm.display_type = "STICK"
    obj = bpy.data.objects.new(FISH_NAME, arm)
    obj.show_in_front = True
    coll.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    up, prev = Vector((0, 0, 1)), None
    z = profile(0.5)[2] - com.z
    for name, x0, x1 in zip(SPINE, JOINTS, JOINTS[1:]):
        bone = arm.edit_bones.new(name)
        bone.head, bone.tail = (x0 - com.x, 0, z), (x1 - com.x, 0, z)
        bone.parent, bone.use_connect = prev, prev is not None
        bone.align_roll(up)
        prev = bone
    for side, name in ((1, PECTORALS[0]), (-1, PECTORALS[1])):
        bone = arm.edit_bones.new(name)
        bone.head = pectoral_base(side) - com
        bone.tail = bone.head + Vector((-0.008, side * 0.0035, -0.002))
        bone.parent = arm.edit_bones[SPINE[1]]
        bone.align_roll(up)
    bpy.ops.object.mode_set(mode="OBJECT")
    set_rotation_mode(obj)
    return obj


def set_rotation_mode(arm_obj):
    """Use XYZ Euler on all pose bones."""
    for pb in arm_obj.pose.bones:
        pb.rotation_mode = "XYZ"


def build_fish(coll):
    """Rigged template fish: armature object with its skinned body child."""
    com = centre_of_mass()
    arm = build_armature(coll, com)
    body = build_fish_mesh(coll, com)
    body.parent = arm
    mod = body.modifiers.new("Armature", "ARMATURE")
    mod.object = arm
    return arm, body


def fish_positions(rng, count):
    """Seeded, non-overlapping fish centres inside the tank."""
    lo, hi = tank_bounds()
    lo = lo + Vector((0.07, 0.07, 0.12))
    hi = hi - Vector((0.07, 0.07, 0.07))
    spots = []
    while len(spots) < count:
        p = Vector([rng.uniform(a, b) for a, b in zip(lo, hi)])
        if all((p - q).length > 0.11 for q in spots):
            spots.append(p)
    return spots


def build_school(coll, rng):
    """Template fish plus linked-data copies, 12 in total."""
    arm, body = build_fish(coll)
    fish = [arm]
    for i in range(1, FISH_COUNT):
        name = f"{FISH_NAME}.{i:03d}"
        arm_c, body_c = arm.copy(), body.copy()
        arm_c.name, body_c.name = name, name + ".Body"
        coll.objects.link(arm_c)
        coll.objects.link(body_c)
        body_c.parent = arm_c
        body_c.modifiers["Armature"].object = arm_c
        set_rotation_mode(arm_c)
        fish.append(arm_c)
    for obj, loc in zip(fish, fish_positions(rng, FISH_COUNT)):
        obj.location = loc
        obj.rotation_euler = (0.0, 0.0, rng.uniform(-math.pi, math.pi))
    return fish


# ---------------------------------------------------------- scene setup
def build_lights_camera(coll):
    """Top area light, key/fill lights, the front camera (the whole tank) and the close
    camera of the demo clip (CLOSE_CAMERA)."""
    specs = [
        ("TopLight", (0, 0, 0.85), (0, 0, 0), 30.0, (0.9, 0.45)),
        ("KeyLight", (-0.6, -1.0, 0.9), (0.9, 0, -0.55), 20.0, (0.6, 0.6)),
        ("FillLight", (0.9, -0.9, 0.4), (1.3, 0, 0.8), 6.0, (0.5, 0.5)),
    ]
    for name, loc, rot, power, (sx, sy) in specs:
        light = bpy.data.lights.new(name, "AREA")
        light.energy, light.shape = power, "RECTANGLE"
        light.size, light.size_y = sx, sy
        obj = bpy.data.objects.new(name, light)
        obj.location, obj.rotation_euler = loc, rot
        coll.objects.link(obj)
    cam_obj = camera(coll, "Camera", 50.0, (0.0, -1.68, 0.5), 81.0)
    close = camera(coll, CLOSE_CAMERA, *CLOSE_SHOT)
    close.data.clip_start = past_front(close, -(TANK_DIMS[1] / 2 - 0.001))
    bpy.context.scene.camera = cam_obj
    return cam_obj


def camera(coll, name, lens, location, tilt):
    """A camera looking along +Y, tilted ``tilt`` degrees up from straight down."""
    cam_obj = bpy.data.objects.new(name, bpy.data.cameras.new(name))
    cam_obj.data.lens = lens
    cam_obj.location = location
    cam_obj.rotation_euler = (math.radians(tilt), 0.0, 0.0)
    coll.objects.link(cam_obj)
    return cam_obj


def past_front(cam_obj, front_y, margin=0.005):
    """A near clip distance just past the plane y = ``front_y`` (the water's front
    face) over the whole view: the camera's rays start in the water, so the clip's
    frames skip the front pane and the water's face (a fifth of a frame's time at one
    sample; the fish are seen without that pane's tint, as from behind the glass)."""
    cam, rot = cam_obj.data, cam_obj.rotation_euler.to_matrix()
    forward, right, up = rot @ Vector((0, 0, -1)), rot @ Vector((1, 0, 0)), rot @ Vector((0, 1, 0))
    half_w = cam.sensor_width / 2 / cam.lens
    half_h = half_w * RESOLUTION[1] / RESOLUTION[0]
    depth = 0.0
    for sx in (-1, 1):
        for sy in (-1, 1):
            d = forward + right * (sx * half_w) + up * (sy * half_h)
            t = (front_y - cam_obj.location.y) / d.y  # the ray meets the plane at t d
            depth = max(depth, t * d.dot(forward))  # planar depth: the near plane's
    return depth + margin


def setup_world(scene):
    """Soft blue-grey world background."""
    world = bpy.data.worlds.new("World")
    if world.node_tree is None:  # bpy < 5.0
        world.use_nodes = True
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.42, 0.5, 0.6, 1.0)
    bg.inputs["Strength"].default_value = 0.45
    world.color = (0.42, 0.5, 0.6)
    scene.world = world


def setup_render(scene):
    """Small, fast render defaults for Cycles and EEVEE (they travel with the file).

    Clamped indirect light and blurred glossy paths: no fireflies through the glass at
    low sample counts; the glass and the water, clear to shadow rays, are skipped by
    them (the same light, fewer shader calls); one seed for every frame: the noise left
    on the sand and the rocks stays put from frame to frame (a clip's static scenery does
    not shimmer).
    """
    scene.render.engine = "CYCLES"
    scene.render.resolution_x, scene.render.resolution_y = RESOLUTION
    scene.render.resolution_percentage = 100
    cyc = scene.cycles
    cyc.device, cyc.samples, cyc.preview_samples = "CPU", 16, 8
    cyc.max_bounces, cyc.diffuse_bounces, cyc.glossy_bounces = 4, 1, 1
    cyc.transmission_bounces, cyc.transparent_max_bounces = 4, 8  # 6 clear faces to the back
    cyc.caustics_reflective = cyc.caustics_refractive = False
    cyc.sample_clamp_indirect, cyc.blur_glossy = 1.0, 1.0
    cyc.use_animated_seed, cyc.seed = False, 0
    cyc.use_denoising = oidn_available()
    if cyc.use_denoising:
        cyc.denoiser, cyc.denoising_input_passes = "OPENIMAGEDENOISE", "RGB_ALBEDO_NORMAL"
    scene.eevee.taa_render_samples = 32
    scene.frame_start, scene.frame_end = 1, 240
    scene.render.filepath = "//render/aquarium_"  # frames next to the file (render farms)
    scene.render.image_settings.file_format = "PNG"
    scene.render.fps, scene.render.fps_base = 24, 1.0


def oidn_available():
    """True when this Cycles build has OpenImageDenoise."""
    try:
        import _cycles
    except ImportError:
        return False
    return bool(getattr(_cycles, "with_openimagedenoise", False))


def configure_lifefish(scene):
    """Store the LifeFish settings in the scene: tank, food, obstacles and the school.

    The add-on is registered from this repository (unless some LifeFish is already
    registered); each School armature becomes a fish with the 'sapphire_devil' preset,
    its own seed and the 'caudal_fin' bone. Returns True when the settings were stored.
    """
    if REPO_ROOT not in sys.path:
        sys.path.insert(0, REPO_ROOT)
    if not hasattr(bpy.types.Scene, "lifefish"):
        import lifefish_addon

        lifefish_addon.register()
    from lifefish_addon.blender.props import set_params
    from lifefish_addon.core.params import load_preset

    settings = scene.lifefish
    settings.tank = bpy.data.objects["Tank"]
    settings.food = bpy.data.collections["Food"]
    settings.obstacles = bpy.data.collections["Obstacles"]
    params = load_preset("sapphire_devil")
    fish = sorted((o for o in bpy.data.collections["School"].objects
                   if o.type == "ARMATURE"), key=lambda o: o.name)
    for seed, obj in enumerate(fish):
        lf = obj.lifefish
        lf.enabled = True
        lf.seed = seed
        lf.fin_bone = "caudal_fin"
        set_params(lf.params, params)
        lf.preset = "sapphire_devil"
    return True


def build(out_path: str) -> None:
    """Build the aquarium scene from an empty file and save to out_path."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    rng = random.Random(SEED)
    noise.seed_set(SEED)
    build_tank(collection("Aquarium"))
    decor = collection("Decor")
    build_sand(decor)
    build_rocks(decor, collection("Obstacles"), rng)
    build_food(collection("Food"))
    build_school(collection("School"), rng)
    build_lights_camera(collection("Setup"))
    setup_world(scene)
    setup_render(scene)
    configure_lifefish(scene)
    out_path = os.path.abspath(out_path)
    os.makedirs(os.path.dirname(out_path), exist_ok=True)
    bpy.context.preferences.filepaths.save_version = 0  # no .blend1
    bpy.ops.wm.save_as_mainfile(filepath=out_path, compress=True)


def main(argv=None):
    """Command line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=DEFAULT_OUT, help="output .blend")
    args = parser.parse_args(argv)
    build(args.out)
    print(f"saved {args.out} ({os.path.getsize(args.out)} bytes)")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)  # bpy 4.2's module teardown can crash at exit, after the file is saved
