#!/usr/bin/env python3
"""Write the stress scenes of scenes/stress/: one TOML, OBJ and MTL per scene.

Python 3 standard library only, no arguments. The output is deterministic: random placements
come from the SplitMix64 generator below (not Python's `random`, whose algorithms may change),
and every number is written with a fixed number of decimals, so running this again reproduces
the committed files byte for byte. Check with `python3 generate.py && git diff --exit-code .`.

Conventions, as in scenes/cornell-box/: millimetre-ish units, y up, a room of 550 on a side
with its open side at z = 0 facing the camera at z = -800. The left wall (x = 550) is red and
the right wall (x = 0) green. Every face is a quad whose vertices run counter-clockwise about
its normal; the room's normals face in, boxes' normals face out, and every emitter's normal
(the side it emits to, Mitsuba's convention) faces into the room. Lights sit 0.1 off the
surface they are mounted on, and faces that would lie on another face (the bottom of a box
on the floor, the caps of the thin wall) are left out, so no two faces are coplanar and
overlapping.
"""

import math
import textwrap
from pathlib import Path

HERE = Path(__file__).resolve().parent

# The room: x, y, z in [0, 550]; the camera looks in through the open side z = 0, 2 below the
# room's centre like the Cornell box's camera. Were it at the centre, the seams where the side
# walls meet the floor and ceiling would project onto the image's diagonals, through pixel
# centres: primary rays would hit the seams exactly (the many-lights scene does that on purpose).
W = H = D = 550.0
CAMERA = {
    "position": (275, 273, -800),
    "target": (275, 273, 0),
    "fov": 39.3077,  # the Cornell box's: a 35 mm lens on 25 mm film
    "resolution": (128, 128),
}
VPL_COUNT = 10000
MAX_DEPTH = 4
SEED = 1

# Cornell box reflectances (as in scenes/cornell-box/cornell-box.mtl).
WHITE = (0.725, 0.71, 0.68)
RED = (0.63, 0.065, 0.05)
GREEN = (0.14, 0.45, 0.091)
LAMP_KD = (0.78, 0.78, 0.78)


# --- numbers -------------------------------------------------------------------------------


def num(x, decimals=4):
    """`x` rounded to `decimals`, without trailing zeros or a negative zero."""
    s = f"{x:.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


class SplitMix64:
    """Steele, Lea and Flood's SplitMix64: a small generator with a fixed definition."""

    MASK = (1 << 64) - 1

    def __init__(self, seed):
        self.state = seed & self.MASK

    def next_u64(self):
        self.state = (self.state + 0x9E3779B97F4A7C15) & self.MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & self.MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & self.MASK
        return z ^ (z >> 31)

    def uniform(self, lo=0.0, hi=1.0):
        """A float in [lo, hi) from the top 53 bits."""
        return lo + (hi - lo) * ((self.next_u64() >> 11) * (1.0 / (1 << 53)))


# --- vectors -------------------------------------------------------------------------------


def add(*vs):
    return tuple(sum(c) for c in zip(*vs))


def sub(a, b):
    return tuple(x - y for x, y in zip(a, b))


def mul(v, s):
    return tuple(x * s for x in v)


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def normalize(v):
    return mul(v, 1.0 / math.sqrt(dot(v, v)))


# --- geometry ------------------------------------------------------------------------------


def rect(center, u, v):
    """A quad centred on `center` with half-edges `u` and `v`; its normal is u × v."""
    return [
        sub(sub(center, u), v),
        sub(add(center, u), v),
        add(center, u, v),
        add(sub(center, u), v),
    ]


def aligned(lo, hi, normal):
    """The axis-aligned rectangle spanning `lo`..`hi` (equal in one coordinate) whose normal
    is the unit axis vector `normal`."""
    c = mul(add(lo, hi), 0.5)
    h = mul(sub(hi, lo), 0.5)
    axis = [i for i in range(3) if normal[i] != 0]
    assert len(axis) == 1 and h[axis[0]] == 0, (lo, hi, normal)
    a = axis[0]
    # The other two axes in cyclic order, so that e1 × e2 = +axis.
    i, j = (a + 1) % 3, (a + 2) % 3
    u = tuple(h[i] if k == i else 0.0 for k in range(3))
    v = tuple(h[j] if k == j else 0.0 for k in range(3))
    if normal[a] < 0:
        u, v = v, u
    return rect(c, u, v)


def box(center, half, angle_deg=0.0, skip=()):
    """The faces of a box rotated by `angle_deg` about y, normals out; `skip` names faces
    ("-y", "+x", …) to leave out."""
    t = math.radians(angle_deg)
    ex = (math.cos(t), 0.0, -math.sin(t))
    ey = (0.0, 1.0, 0.0)
    ez = cross(ex, ey)
    hx, hy, hz = (mul(e, h) for e, h in zip((ex, ey, ez), half))
    faces = {
        "+x": (add(center, hx), hy, hz),
        "-x": (sub(center, hx), hz, hy),
        "+y": (add(center, hy), hz, hx),
        "-y": (sub(center, hy), hx, hz),
        "+z": (add(center, hz), hx, hy),
        "-z": (sub(center, hz), hy, hx),
    }
    return [rect(c, u, v) for name, (c, u, v) in faces.items() if name not in skip]


def room(wall_left=RED, wall_right=GREEN):
    """The five faces of the room, normals in: (object name, material, quads)."""
    return [
        ("floor", "white", [aligned((0, 0, 0), (W, 0, D), (0, 1, 0))]),
        ("ceiling", "white", [aligned((0, H, 0), (W, H, D), (0, -1, 0))]),
        ("back_wall", "white", [aligned((0, 0, D), (W, H, D), (0, 0, -1))]),
        ("left_wall", "red", [aligned((W, 0, 0), (W, H, D), (-1, 0, 0))]),
        ("right_wall", "green", [aligned((0, 0, 0), (0, H, D), (1, 0, 0))]),
    ]


def ceiling_light(center, half_x, half_z):
    """A rectangle 0.1 below the ceiling, emitting down."""
    c = (center[0], H - 0.1, center[1])
    return rect(c, (half_x, 0.0, 0.0), (0.0, 0.0, half_z))  # (x, 0, 0) × (0, 0, z) = -y


def quad_normal(q):
    return cross(sub(q[1], q[0]), sub(q[2], q[0]))


# --- writers -------------------------------------------------------------------------------


def write(name, text):
    path = HERE / name
    path.write_text(text, encoding="utf-8", newline="\n")
    return path


def write_obj(name, header, mtl, objects, decimals=4):
    """Write `objects` [(name, material, quads)] as an OBJ; returns its triangle count."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines.append(f"mtllib {mtl}")
    triangles = 0
    for obj_name, material, quads in objects:
        lines.append("")
        lines.append(f"o {obj_name}")
        lines.append(f"usemtl {material}")
        for q in quads:
            assert len(q) == 4
            n = quad_normal(q)
            assert dot(n, n) > 1e-6, (obj_name, q)
            for p in q:
                lines.append("v " + " ".join(num(c, decimals) for c in p))
            lines.append("f -4 -3 -2 -1")
            triangles += 2
    write(name, "\n".join(lines) + "\n")
    return triangles


def write_mtl(name, header, materials):
    """Write `materials` [(name, {"Kd": rgb, …})] as an MTL."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for mat_name, fields in materials:
        lines.append("")
        lines.append(f"newmtl {mat_name}")
        for key in ("Kd", "Ks", "Ns", "Ke"):
            if key in fields:
                value = fields[key]
                if isinstance(value, tuple):
                    value = " ".join(num(c) for c in value)
                else:
                    value = num(value)
                lines.append(f"{key} {value}")
    write(name, "\n".join(lines) + "\n")


def clamp_distance(lo=(0, 0, 0), hi=(W, H, D)):
    """0.05 × half the diagonal of the room: the loader's default, written out so that no
    stray triangle can move it."""
    return 0.05 * 0.5 * math.sqrt(dot(sub(hi, lo), sub(hi, lo)))


def write_toml(name, attack, notes, meshes, camera=CAMERA):
    """Write the scene file. `attack`: the one sentence of what it attacks."""
    lines = [f"# {line}" for line in textwrap.wrap(attack, 93)]
    lines += [f"# {line}".rstrip() for line in notes.splitlines()]
    lines.append("# Written by generate.py: edit that, not this file.")
    c = camera
    lines += [
        f"seed = {SEED}",
        "",
        "[camera]",
        "position = [" + ", ".join(num(x) for x in c["position"]) + "]",
        "target = [" + ", ".join(num(x) for x in c["target"]) + "]",
        "up = [0, 1, 0]",
        f"fov = {num(c['fov'])}",
        "resolution = [" + ", ".join(str(x) for x in c["resolution"]) + "]",
        "",
        "[vpl]",
        f"count = {VPL_COUNT}",
        f"max_depth = {MAX_DEPTH}",
        "# 0.05 × half the room's diagonal (550³): what the loader would derive, fixed here.",
        f"clamp_distance = {num(clamp_distance(), 3)}",
    ]
    for m in meshes:
        lines += ["", "[[mesh]]", f'file = "{m}"']
    write(name, "\n".join(lines) + "\n")


def room_materials(*extra):
    return [
        ("white", {"Kd": WHITE}),
        ("red", {"Kd": RED}),
        ("green", {"Kd": GREEN}),
        *extra,
    ]


SCENES = []


def scene(fn):
    SCENES.append(fn)
    return fn


# --- the scenes ----------------------------------------------------------------------------


@scene
def slats():
    """A 10 × 10 lamp 250 above a grate of 14 thin slats, 300 above the floor."""
    attack = (
        "Attacks visibility sampling with sharp striped shadows: a small, bright lamp shines "
        "through a grate of thin slats onto the floor."
    )
    notes = (
        "A 10 × 10 lamp under the ceiling; 300 above the floor, 14 slats 14 wide and 2 thick\n"
        "with 16-unit gaps, running front to back: stripes about 66 apart, penumbrae about 12."
    )
    objects = room()
    slat_quads = []
    for i in range(14):
        x = 275 + (i - 6.5) * 30
        slat_quads += box((x, 300, 275), (7, 1, 220))
    objects.append(("slats", "white", slat_quads))
    objects.append(("light", "light", [ceiling_light((275, 275), 5, 5)]))
    mtl = room_materials(("light", {"Kd": LAMP_KD, "Ke": (2400, 2000, 1400)}))
    write_mtl("slats.mtl", "Materials of slats.obj (Cornell box reflectances).", mtl)
    tris = write_obj("slats.obj", "The slats scene: room, grate and lamp.", "slats.mtl", objects)
    write_toml("slats.toml", attack, notes, ["slats.obj"])
    return "slats", tris, attack


@scene
def thicket():
    """20,000 thin straws in a canopy between the ceiling lamp and the floor."""
    attack = (
        "Attacks visibility with dense thin occluders: 20,000 straws (thin quads, 1–2 wide) "
        "hang in a canopy between the lamp and the floor."
    )
    notes = (
        "Straws 15–35 long, 1–2 wide, randomly oriented (SplitMix64, seed 8), centres in a slab\n"
        "400–490 above the floor under a Cornell-sized ceiling lamp; a box stands below. The\n"
        "canopy passes about a quarter of the lamp's light straight down. Also the dense-occluder\n"
        "scene of the Embree/BVH cross-check."
    )
    rng = SplitMix64(8)
    straws = []
    for _ in range(20000):
        length = rng.uniform(15, 35)
        width = rng.uniform(1, 2)
        # A uniformly random direction (Archimedes: z uniform, azimuth uniform).
        z = rng.uniform(-1, 1)
        phi = rng.uniform(0, 2 * math.pi)
        r = math.sqrt(max(0.0, 1 - z * z))
        d = (r * math.cos(phi), z, r * math.sin(phi))
        # A random width direction perpendicular to d.
        while True:
            a = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1))
            w = cross(d, a)
            if dot(w, w) > 0.01:
                break
        w = normalize(w)
        reach = 0.5 * length + width  # keep the whole straw inside the room
        c = (
            rng.uniform(reach + 2, W - reach - 2),
            rng.uniform(400, 490),
            rng.uniform(reach + 2, D - reach - 2),
        )
        straws.append(rect(c, mul(d, 0.5 * length), mul(w, 0.5 * width)))
    objects = room()
    objects.append(("box", "white", box((300, 90, 300), (90, 90, 90), 25, skip=("-y",))))
    objects.append(("light", "light", [ceiling_light((275, 280), 65, 52.5)]))
    mtl = room_materials(
        ("straw", {"Kd": (0.6, 0.55, 0.4)}),
        ("light", {"Kd": LAMP_KD, "Ke": (60, 45, 18)}),
    )
    write_mtl("thicket.mtl", "Materials of thicket.obj and thicket-straws.obj.", mtl)
    tris = write_obj("thicket.obj", "The thicket scene: room, box and lamp.", "thicket.mtl", objects)
    tris += write_obj(
        "thicket-straws.obj",
        "The thicket's 20,000 straws (thin quads), written by generate.py.",
        "thicket.mtl",
        [("straws", "straw", straws)],
        decimals=1,
    )
    write_toml("thicket.toml", attack, notes, ["thicket.obj", "thicket-straws.obj"])
    return "thicket", tris, attack


@scene
def glossy():
    """The room with a glossy floor (Kd 0.1, Ks 0.8, Ns 300) and a box on it."""
    attack = (
        "Attacks the glossy lobe: a near-mirror floor (Ks 0.8, Ns 300, Kd 0.1) reflects the "
        "lamp, the walls and a box, so single VPLs show up as spikes."
    )
    notes = "The room with a Cornell-sized lamp, a glossy floor and one 170-unit box turned 20°."
    objects = room()
    objects[0] = ("floor", "glossy_floor", objects[0][2])
    objects.append(("box", "white", box((330, 85, 330), (85, 85, 85), 20, skip=("-y",))))
    objects.append(("light", "light", [ceiling_light((275, 280), 65, 52.5)]))
    mtl = room_materials(
        ("glossy_floor", {"Kd": (0.1, 0.1, 0.1), "Ks": (0.8, 0.8, 0.8), "Ns": 300}),
        ("light", {"Kd": LAMP_KD, "Ke": (17, 12, 4)}),
    )
    write_mtl("glossy.mtl", "Materials of glossy.obj.", mtl)
    tris = write_obj("glossy.obj", "The glossy scene: room, box and lamp.", "glossy.mtl", objects)
    write_toml("glossy.toml", attack, notes, ["glossy.obj"])
    return "glossy", tris, attack


@scene
def corner_light():
    """A 24 × 24 lamp facing into the top back right corner."""
    attack = (
        "Attacks indirect light: a tiny lamp faces into the top back corner, so only the "
        "corner is lit directly and most of the light the camera sees has bounced."
    )
    notes = (
        "A 24 × 24 lamp 78 from the corner (0, 550, 550), its emitting side towards the corner\n"
        "and its dark back to the camera; a box on the floor casts the bounced light's shadow."
    )
    corner = (0.0, H, D)
    n = normalize((-1.0, 1.0, 1.0))  # towards the corner
    center = sub(corner, mul(n, 45 * math.sqrt(3)))
    u = normalize(cross((0.0, 1.0, 0.0), n))
    v = cross(n, u)  # u × v = n
    lamp = rect(center, mul(u, 12), mul(v, 12))
    assert dot(quad_normal(lamp), n) > 0
    objects = room()
    objects.append(("box", "white", box((340, 100, 260), (75, 100, 75), -15, skip=("-y",))))
    objects.append(("light", "light", [lamp]))
    mtl = room_materials(("light", {"Kd": LAMP_KD, "Ke": (900, 700, 450)}))
    write_mtl("corner-light.mtl", "Materials of corner-light.obj.", mtl)
    tris = write_obj(
        "corner-light.obj", "The corner-light scene: room, box and lamp.", "corner-light.mtl", objects
    )
    write_toml("corner-light.toml", attack, notes, ["corner-light.obj"])
    return "corner-light", tris, attack


def hue(h, s=0.75):
    """An RGB colour of hue `h` in [0, 1), saturation `s` and value 1."""
    h6 = (h % 1.0) * 6
    i = int(h6)
    f = h6 - i
    p, q, t = 1 - s, 1 - s * f, 1 - s * (1 - f)
    return [(1, t, p), (q, 1, p), (p, 1, t), (p, q, 1), (t, p, 1), (1, p, q)][i]


@scene
def many_lights():
    """100 small coloured lamps, most along the seams of walls and ceiling."""
    attack = (
        "Attacks light clustering and seams: 100 small lamps of different colours, most at the "
        "seams where the walls meet the ceiling and each other."
    )
    notes = (
        "12 × 12 lamps, each 0.1 off its surface: 30 on the ceiling with an edge 0.5 from a wall,\n"
        "30 on the walls with an edge 0.5 below the ceiling, 10 on the back wall 0.5 from a side\n"
        "wall, 10 on the side walls 0.5 above the floor, 20 spread over the ceiling. The camera is\n"
        "at the room's centre height, so the pixels on the image's diagonals see the seams of the\n"
        "side walls with floor and ceiling exactly: the corner-seam scene of the Embree/BVH\n"
        "cross-check."
    )
    rng = SplitMix64(5)
    s = 6.0  # half size
    g = 0.5  # gap to the neighbouring surface
    lamps = []  # (center, u, v) with u × v facing into the room

    def along(count, lo, hi):
        """`count` jittered positions in [lo, hi], one per equal slot."""
        step = (hi - lo) / count
        return [lo + step * (k + 0.5) + rng.uniform(-0.25, 0.25) * step for k in range(count)]

    y_top = H - g - s  # centre height of a lamp on a wall just under the ceiling
    y_ceiling = H - 0.1
    # Ceiling, at the seams with the left, right and back walls (10 each), emitting down.
    for t in along(10, 40, 510):
        lamps.append(((W - g - s, y_ceiling, t), (s, 0, 0), (0, 0, s)))
    for t in along(10, 40, 510):
        lamps.append(((g + s, y_ceiling, t), (s, 0, 0), (0, 0, s)))
    for t in along(10, 40, 510):
        lamps.append(((t, y_ceiling, D - g - s), (s, 0, 0), (0, 0, s)))
    # Walls, just under the ceiling seam (10 each), emitting into the room.
    for t in along(10, 40, 510):
        lamps.append(((W - 0.1, y_top, t), (0, 0, s), (0, s, 0)))  # normal -x
    for t in along(10, 40, 510):
        lamps.append(((0.1, y_top, t), (0, s, 0), (0, 0, s)))  # normal +x
    for t in along(10, 40, 510):
        lamps.append(((t, y_top, D - 0.1), (0, s, 0), (s, 0, 0)))  # normal -z
    # Back wall at the vertical seams with the side walls (5 each).
    for t in along(5, 60, 480):
        lamps.append(((W - g - s, t, D - 0.1), (0, s, 0), (s, 0, 0)))
    for t in along(5, 60, 480):
        lamps.append(((g + s, t, D - 0.1), (0, s, 0), (s, 0, 0)))
    # Side walls at the floor seam (5 each).
    for t in along(5, 60, 480):
        lamps.append(((W - 0.1, g + s, t), (0, 0, s), (0, s, 0)))
    for t in along(5, 60, 480):
        lamps.append(((0.1, g + s, t), (0, s, 0), (0, 0, s)))
    # Spread over the ceiling: a jittered 5 × 4 grid away from the walls.
    for i in range(5):
        for k in range(4):
            x = 90 + i * 92.5 + rng.uniform(-25, 25)
            z = 100 + k * 116 + rng.uniform(-25, 25)
            lamps.append(((x, y_ceiling, z), (s, 0, 0), (0, 0, s)))
    assert len(lamps) == 100
    objects = room()
    objects.append(("box", "white", box((290, 110, 300), (80, 110, 80), 30, skip=("-y",))))
    materials = []
    for k, (c, u, v) in enumerate(lamps):
        q = rect(c, u, v)
        # Into the room: a step along the normal stays inside, a step against it leaves.
        n = normalize(quad_normal(q))
        inside = add(c, n)
        assert all(0 < inside[a] < (W, H, D)[a] for a in range(3)), (k, c, n)
        name = f"lamp{k:03d}"
        objects.append((name, name, [q]))
        rgb = hue(k * 0.618034)
        # The same luminance for every colour.
        lum = 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
        materials.append((name, {"Kd": LAMP_KD, "Ke": mul(rgb, 40 / lum)}))
    mtl = room_materials(*materials)
    write_mtl("many-lights.mtl", "Materials of many-lights.obj: 100 lamps of equal luminance.", mtl)
    tris = write_obj(
        "many-lights.obj", "The many-lights scene: room, box and 100 lamps.", "many-lights.mtl", objects
    )
    # The camera at the room's centre height: the seams of the side walls with the floor and
    # ceiling project onto the image's diagonals, so the centres of the pixels on them see the
    # seams exactly and their gather points sit on two surfaces at once.
    camera = dict(CAMERA, position=(275, 275, -800), target=(275, 275, 0))
    write_toml("many-lights.toml", attack, notes, ["many-lights.obj"], camera)
    return "many-lights", tris, attack


@scene
def thin_wall():
    """A wall 1 unit thick splits the room; the lamp is on one side, a doorway at the back."""
    attack = (
        "Attacks light leaks: a wall 1 unit thick splits the room, the lamp is on its left side, "
        "and the right side may receive light only through a doorway at the back."
    )
    notes = (
        "The wall's faces are at x = 274.5 and 275.5, from the floor to the ceiling and from the\n"
        "open front to the back wall; the doorway is 90 wide and 180 high, 380–470 from the front.\n"
        "The camera looks at the wall's 1-unit edge: the left half of the image is lit, the right\n"
        "half dark but for the light through the doorway."
    )
    x0, x1 = 274.5, 275.5
    z0, z1, top = 380.0, 470.0, 180.0
    wall = []
    for x, nx in ((x1, 1), (x0, -1)):
        nrm = (nx, 0, 0)
        # Below and above the lintel's height, in front of, above and behind the doorway:
        # neighbouring quads share whole edges (no T-junctions, through which rays slip).
        wall.append(aligned((x, 0, 0), (x, top, z0), nrm))
        wall.append(aligned((x, top, 0), (x, H, z0), nrm))
        wall.append(aligned((x, top, z0), (x, H, z1), nrm))
        wall.append(aligned((x, top, z1), (x, H, D), nrm))
        wall.append(aligned((x, 0, z1), (x, top, D), nrm))
    wall.append(aligned((x0, 0, 0), (x1, H, 0), (0, 0, -1)))  # the front edge, to the camera
    wall.append(aligned((x0, 0, z0), (x1, top, z0), (0, 0, 1)))  # the doorway's sides
    wall.append(aligned((x0, 0, z1), (x1, top, z1), (0, 0, -1)))
    wall.append(aligned((x0, top, z0), (x1, top, z1), (0, -1, 0)))  # its lintel
    objects = room()
    objects.append(("wall", "white", wall))
    objects.append(("light", "light", [ceiling_light((412.5, 275), 60, 60)]))
    mtl = room_materials(("light", {"Kd": LAMP_KD, "Ke": (17, 12, 4)}))
    write_mtl("thin-wall.mtl", "Materials of thin-wall.obj.", mtl)
    tris = write_obj(
        "thin-wall.obj", "The thin-wall scene: room, wall with a doorway, lamp.", "thin-wall.mtl", objects
    )
    write_toml("thin-wall.toml", attack, notes, ["thin-wall.obj"])
    return "thin-wall", tris, attack


def main():
    for fn in SCENES:
        name, tris, attack = fn()
        print(f"{name}: {tris} triangles. {attack}")


if __name__ == "__main__":
    main()
