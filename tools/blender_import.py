"""Open an `svm-insert --export-scene` glTF in Blender, ready to render in Cycles.

Usage:  blender --python tools/blender_import.py -- scene.gltf

It empties the start-up scene, imports the .gltf (Blender's bundled glTF importer), makes its
camera the scene camera with the exported intrinsics (focal, principal-point shift, the photo's
resolution), shows the photo as the camera's background image, marks the ground as a Cycles
shadow catcher, turns on a transparent film, and sets the sun's strength and the world's colour
from the renderer's lighting. Render (F12) gives the props and their shadows over transparency,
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
    ambient = sun_extras["ambient"]
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.use_nodes = True
    world_bg = world.node_tree.nodes.get("Background")
    if world_bg is not None:
        world_bg.inputs["Color"].default_value = (*ambient, 1.0)
        world_bg.inputs["Strength"].default_value = 1.0
    return doc, scene


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(argv) != 1:
        sys.exit("usage: blender --python tools/blender_import.py -- scene.gltf")
    setup_scene(argv[0])


if __name__ == "__main__":
    main()
