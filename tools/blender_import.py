"""Open an `svm-insert --export-scene` glTF in Blender, ready to render in Cycles.

Usage:  blender --python tools/blender_import.py -- scene.gltf

It empties the start-up scene, imports the .gltf (Blender's bundled glTF importer), makes its
camera the scene camera with the exported intrinsics (focal, principal-point shift, the photo's
resolution), shows the photo as the camera's background image, marks the ground as a Cycles
shadow catcher with a Lambertian material of the exported albedo, turns on a transparent film,
and sets the sun's strength and the world (the renderer's sky, with the photo's variation) from
the renderer's lighting. The photo's exposure and white-balance gains (the sun's
`extras.exposure`) and the look's blur (the camera's `extras.look_blur_sigma_px`), which the
renderer puts on its props, are not applied: multiply the render by the gains in the compositor
to match it. Render (F12) gives the props and their shadows over transparency,
to composite over the photo (the camera's `extras.background`).

The numbers come from the camera's `extras` (see src/scene_export.rs): `focal_px`,
`image_width_px`, `image_height_px`, `shift_x`, `shift_y` (Blender's lens shift, fractions of the
larger image side, sensor fit Auto) and `background` (relative to the .gltf, or absolute).
"""

import json
import math
import os
import sys

import bpy

try:
    import numpy

    # Debian's Blender 3.4.1 glTF importer still uses `np.bool`, removed in numpy 1.24 (Debian 12
    # ships 1.24.2): give it back the builtin it was an alias of.
    if not hasattr(numpy, "bool"):
        numpy.bool = bool
except ImportError:  # Blender's own builds bundle numpy; Debian's needs python3-numpy
    pass

# Sensor width (mm) the lens is expressed against; any value works with sensor fit "AUTO".
SENSOR_WIDTH_MM = 36.0
# Near and far clip (m): the renderer's near plane; far past the 200 m ground.
CLIP_START_M = 0.05
CLIP_END_M = 1000.0


# Cycles' Sun of strength 1 lights a white diffuse surface facing it to a radiance of 1/pi (it is
# an irradiance in W/m^2; measured with Blender 3.4), while the renderer's sun of intensity 1
# lights it to 1: the strength is the intensity times pi. A world colour c gives radiance c in
# both.
SUN_STRENGTH_PER_INTENSITY = math.pi


def setup_scene(path):
    """Import the exported scene at `path` and set camera, film, shadow catcher and lights;
    returns the glTF document (a dict) and the Blender scene."""
    path = os.path.abspath(path)
    with open(path, encoding="utf-8") as f:
        doc = json.load(f)
    extras = doc["cameras"][0]["extras"]

    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    bpy.ops.import_scene.gltf(filepath=path)
    scene = bpy.context.scene

    cam_obj = next(o for o in scene.objects if o.type == "CAMERA")
    scene.camera = cam_obj
    cam = cam_obj.data
    width = int(round(extras["image_width_px"]))
    height = int(round(extras["image_height_px"]))
    cam.type = "PERSP"
    cam.sensor_fit = "AUTO"
    cam.sensor_width = SENSOR_WIDTH_MM
    cam.lens = extras["focal_px"] * SENSOR_WIDTH_MM / max(width, height)
    cam.shift_x = extras["shift_x"]
    cam.shift_y = extras["shift_y"]
    cam.clip_start = CLIP_START_M
    cam.clip_end = CLIP_END_M

    background = extras["background"]
    if not os.path.isabs(background):
        background = os.path.join(os.path.dirname(path), background)
    cam.show_background_images = True
    bg = cam.background_images.new()
    bg.image = bpy.data.images.load(background, check_existing=True)
    bg.frame_method = "STRETCH"
    bg.alpha = 1.0

    render = scene.render
    render.engine = "CYCLES"
    render.resolution_x = width
    render.resolution_y = height
    render.resolution_percentage = 100
    render.pixel_aspect_x = render.pixel_aspect_y = 1.0
    render.film_transparent = True

    for obj in scene.objects:
        if obj.name.split(".")[0] == "ground":
            if hasattr(obj, "is_shadow_catcher"):  # Blender 3.0 and later
                obj.is_shadow_catcher = True
            else:
                obj.cycles.is_shadow_catcher = True
            lambertian_ground(obj)

    # The renderer's sun irradiance and ambient (linear), instead of the importer's lux
    # conversion (see SUN_STRENGTH_PER_INTENSITY).
    sun_node = next(n for n in doc["nodes"] if n.get("name") == "sun")
    light = doc["extensions"]["KHR_lights_punctual"]["lights"][0]
    sun_extras = sun_node["extras"]
    for obj in scene.objects:
        if obj.type == "LIGHT" and obj.data.type == "SUN":
            obj.data.energy = light["intensity"] * SUN_STRENGTH_PER_INTENSITY
            if "sun_angle_deg" in sun_extras:  # the disc that makes the renderer's penumbra
                obj.data.angle = math.radians(sun_extras["sun_angle_deg"])
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.use_nodes = True
    world_bg = world.node_tree.nodes.get("Background")
    if world_bg is not None:
        world_bg.inputs["Strength"].default_value = 1.0
        if "ambient_sh" in sun_extras and "ground_radiance" in sun_extras:
            sky_world(world.node_tree, world_bg, sun_extras)
        else:  # an export before the photo's environment: a uniform sky
            world_bg.inputs["Color"].default_value = (*sun_extras["ambient"], 1.0)
    return doc, scene


def lambertian_ground(obj):
    """Give the ground a Lambertian (Diffuse BSDF, roughness 0) material of its exported albedo,
    as the renderer models the ground (its radiance is albedo times irradiance / pi): the
    importer's Principled BSDF adds a specular layer (specular 0.5) and Disney diffuse, which
    light a grazing sun's ground ~20 % brighter (measured with Blender 3.4 at a 15 degree sun)
    and so deepen every shadow on it."""
    if not obj.material_slots or obj.material_slots[0].material is None:
        return
    mat = obj.material_slots[0].material
    bsdf = next((n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED"), None)
    out = next((n for n in mat.node_tree.nodes if n.type == "OUTPUT_MATERIAL"), None)
    if bsdf is None or out is None:
        return
    diffuse = mat.node_tree.nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = bsdf.inputs["Base Color"].default_value
    diffuse.inputs["Roughness"].default_value = 0.0
    mat.node_tree.links.new(diffuse.outputs["BSDF"], out.inputs["Surface"])


# Normalisations of the real spherical harmonics of order <= 2 (src/lighting/environment.rs).
SH_Y00 = 0.28209479177387814
SH_Y1 = 0.4886025119029199
SH_Y2 = 1.0925484305920792
SH_Y20 = 0.31539156525252
SH_Y22 = 0.5462742152960396


def sky_world(tree, background, extras):
    """The renderer's sky as the world: above the horizon the sky's mean radiance (`ambient`)
    plus the photo's variation around the renderer's two hemispheres (the exported radiance
    coefficients `ambient_sh` less those of a uniform `ambient` sky over a uniform
    `ground_radiance` ground), below it the sunlit ground's radiance (hidden by the ground
    plane, which bounces the light itself, out to its edge).

    The sky is not the coefficients' own order-2 radiance: that smooths the step at the horizon
    (half the sky's radiance there, 1.25 times it at the zenith), which would light the props' sides
    with less sky than the renderer's hemispheres give; the hemispheres' means are exact and only
    the photo's (smaller) variation is order 2."""
    sky = extras["ambient"]
    ground = extras["ground_radiance"]
    sh = extras["ambient_sh"]
    # Coefficients of the two uniform hemispheres (environment::hemispheres).
    dc = math.sqrt(4.0 * math.pi)
    dy = 2.0 * math.pi * SH_Y1
    var = [list(c) for c in sh]
    for ch in range(3):
        var[0][ch] -= dc * 0.5 * (sky[ch] + ground[ch])
        var[1][ch] -= dy * 0.5 * (sky[ch] - ground[ch])

    nodes, links = tree.nodes, tree.links

    def math_node(op, a, b=None):
        n = nodes.new("ShaderNodeMath")
        n.operation = op
        for i, v in enumerate((a, b)):
            if v is None:
                continue
            if isinstance(v, (int, float)):
                n.inputs[i].default_value = v
            else:
                links.new(v, n.inputs[i])
        return n.outputs[0]

    def vec_node(op, a, b=None, scale=None):
        n = nodes.new("ShaderNodeVectorMath")
        n.operation = op
        for i, v in enumerate((a, b)):
            if v is None:
                continue
            if isinstance(v, (list, tuple)):
                n.inputs[i].default_value = v
            else:
                links.new(v, n.inputs[i])
        if scale is not None:
            links.new(scale, n.inputs["Scale"])
        return n.outputs[0]

    # A world shader's generated coordinate is the ray's direction (Blender: z up); the glTF
    # importer maps glTF (x, y, z) to Blender (x, -z, y).
    coord = nodes.new("ShaderNodeTexCoord")
    sep = nodes.new("ShaderNodeSeparateXYZ")
    links.new(coord.outputs["Generated"], sep.inputs[0])
    x = sep.outputs["X"]
    y = sep.outputs["Z"]
    z = math_node("MULTIPLY", sep.outputs["Y"], -1.0)
    basis = [
        None,
        math_node("MULTIPLY", y, SH_Y1),
        math_node("MULTIPLY", z, SH_Y1),
        math_node("MULTIPLY", x, SH_Y1),
        math_node("MULTIPLY", math_node("MULTIPLY", x, y), SH_Y2),
        math_node("MULTIPLY", math_node("MULTIPLY", y, z), SH_Y2),
        math_node("MULTIPLY", math_node("SUBTRACT", math_node("MULTIPLY",
                  math_node("MULTIPLY", y, y), 3.0), 1.0), SH_Y20),
        math_node("MULTIPLY", math_node("MULTIPLY", x, z), SH_Y2),
        math_node("MULTIPLY", math_node("SUBTRACT", math_node("MULTIPLY", x, x),
                  math_node("MULTIPLY", z, z)), SH_Y22),
    ]
    acc = vec_node("ADD", [sky[c] + var[0][c] * SH_Y00 for c in range(3)], [0.0, 0.0, 0.0])
    for k in range(1, 9):
        acc = vec_node("ADD", acc, vec_node("SCALE", list(var[k]), scale=basis[k]))
    acc = vec_node("MAXIMUM", acc, [0.0, 0.0, 0.0])
    # Above the horizon the sky, below it the ground.
    mix = nodes.new("ShaderNodeMixRGB")
    mix.blend_type = "MIX"
    links.new(math_node("GREATER_THAN", y, 0.0), mix.inputs["Fac"])
    mix.inputs["Color1"].default_value = (*ground, 1.0)
    links.new(acc, mix.inputs["Color2"])
    links.new(mix.outputs["Color"], background.inputs["Color"])


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(argv) != 1:
        sys.exit("usage: blender --python tools/blender_import.py -- scene.gltf")
    setup_scene(argv[0])


if __name__ == "__main__":
    main()
