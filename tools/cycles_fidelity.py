"""How close svm-insert's props and shadows are to Blender Cycles on the same scene.

Usage (one run of svm-insert writes both inputs):

    svm-insert photo.jpg --prop chair.glb --height 1.0 --export-scene run/scene.gltf --layers run/
    blender -b --python tools/cycles_fidelity.py -- run/scene.gltf run/ [--samples 128] \
        [--percent 100] [--threshold 0.1] [--out DIR]

It imports the scene as `tools/blender_import.py` does (camera, sun, sky, ground shadow catcher,
props), renders twice with Cycles over the rectangle the props and their shadows cover (from the
layers, grown by a margin): once with the ground as a shadow catcher (its alpha is the shadow
matte) and once with the ground hidden from the camera but still lighting the props (their alpha
is the prop mask, their colour the reference), writes `compare.png` there (the shadow mattes
and props side by side, ours left) and compares them with the layers the run
wrote, `prop.png` (straight-alpha sRGB) and `shadow.png` (the matte), and prints:

- shadow-matte IoU: pixels with opacity >= threshold in each (outside both props);
- mean shadow-opacity difference: mean |ours - Cycles| over the pixels where either is >= 0.02;
- prop-mask IoU: pixels with alpha >= 0.5 in each;
- mean colour difference on the prop: sum |ours - Cycles| / sum Cycles over the three linear
  channels of the pixels both cover fully (alpha >= 0.99), and the brightness ratio.

Cycles renders with a 1-pixel box pixel filter (the renderer's MSAA resolve); its render then goes
through the run's camera as our layers did: the photo's exposure and white-balance gains (the sun
node's `extras.exposure`) on the prop colour and the look's Gaussian blur (the camera's
`extras.look_blur_sigma_px`) on the props and the catcher's alpha. It also prints the colour
difference of 3x3 box means of both props (a diagnostic: the shading without the texture's grain)
and writes `differences.png` (mattes' difference | props' luminance ratio; red where ours is
more opaque or darker, blue where Cycles' is).
Both mattes are smoothed with a 3x3 box before comparing (Cycles' per-pixel sampling noise).
`--percent` renders at a fraction of the photo's resolution (50 or 25; our layers are box-filtered
to match). Not run in CI: Debian's Blender 3.4.1 (`apt-get install -y blender`), no numpy needed.
Cycles is told to use two threads.
"""

import math
import os
import sys

import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_import  # noqa: E402  (Blender's Python finds it beside this script)

# Pixels where either matte is at least this opaque make up the shadow region of the mean
# difference (below it both renderers leave the photo visually untouched).
SHADOW_REGION_OPACITY = 0.02
# The render rectangle is the layers' nonzero area grown by this fraction of its size per side.
MARGIN_FRACTION = 0.15
# Prop pixels: alpha at least this for the mask, at least FULL_ALPHA for the colour comparison.
MASK_ALPHA = 0.5
FULL_ALPHA = 0.99
# Pixels within this alpha of a prop (in either) are excluded from the shadow comparison.
PROP_EXCLUDE_ALPHA = 0.01
# Width of Cycles' box pixel filter (pixels): one pixel, as the renderer's MSAA resolve.
PIXEL_FILTER_WIDTH_PX = 1.0
# Rec. 709 luminance.
LUMA = (0.2126, 0.7152, 0.0722)


def srgb_to_linear(c):
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    opts = {"samples": 128, "percent": 100, "threshold": 0.1, "out": None}
    pos = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a.startswith("--") and a[2:] in opts:
            conv = str if a[2:] == "out" else (float if a[2:] == "threshold" else int)
            opts[a[2:]] = conv(argv[i + 1])
            i += 2
        else:
            pos.append(a)
            i += 1
    if len(pos) != 2 or opts["percent"] not in (25, 50, 100):
        sys.exit("usage: blender -b --python tools/cycles_fidelity.py -- SCENE.gltf LAYERS_DIR "
                 "[--samples N] [--percent 100|50|25] [--threshold T] [--out DIR]")
    return pos[0], pos[1], opts


def load_layer(path):
    """A PNG as (width, height, flat float RGBA list, bottom row first), raw values 0..1."""
    img = bpy.data.images.load(os.path.abspath(path), check_existing=False)
    img.colorspace_settings.name = "Non-Color"
    w, h = img.size
    px = list(img.pixels[:])
    bpy.data.images.remove(img)
    return w, h, px


def downsample(w, h, px, k):
    """Box-filter a flat RGBA list by an integer factor k."""
    if k == 1:
        return w, h, px
    ow, oh = w // k, h // k
    out = [0.0] * (ow * oh * 4)
    norm = 1.0 / (k * k)
    for y in range(oh):
        for x in range(ow):
            o = (y * ow + x) * 4
            for dy in range(k):
                row = ((y * k + dy) * w + x * k) * 4
                for dx in range(k):
                    i = row + dx * 4
                    for c in range(4):
                        out[o + c] += px[i + c]
            for c in range(4):
                out[o + c] *= norm
    return ow, oh, out


def box3(w, h, v):
    """3x3 box blur of a one-channel list (edges clamp)."""
    tmp = [0.0] * (w * h)
    for y in range(h):
        r = y * w
        for x in range(w):
            a, b = max(x - 1, 0), min(x + 1, w - 1)
            tmp[r + x] = (v[r + a] + v[r + x] + v[r + b]) / 3.0
    out = [0.0] * (w * h)
    for y in range(h):
        a, b = max(y - 1, 0) * w, min(y + 1, h - 1) * w
        r = y * w
        for x in range(w):
            out[r + x] = (tmp[a + x] + tmp[r + x] + tmp[b + x]) / 3.0
    return out


def gaussian_kernel(sigma):
    """The renderer's look blur kernel (src/composite/look/blur.rs `kernel`): radius ceil(3 sigma),
    normalised."""
    r = math.ceil(3.0 * sigma)
    k = [math.exp(-0.5 * (i / sigma) ** 2) for i in range(-r, r + 1)]
    s = sum(k)
    return [v / s for v in k]


def blur_planes(w, h, planes, sigma, box):
    """Blur one-channel lists by a Gaussian of `sigma` pixels (zero outside the image), as the
    camera's look blurs our layers; only rows/columns of `box` = (x0, y0, x1, y1) are computed
    (the render border: zero outside it)."""
    if not sigma or sigma <= 0.0:
        return planes
    k = gaussian_kernel(sigma)
    r = len(k) // 2
    x0, y0, x1, y1 = box
    out = []
    for v in planes:
        tmp = [0.0] * (w * h)
        for y in range(y0, y1):
            row = y * w
            for x in range(max(x0 - r, 0), min(x1 + r, w)):
                acc = 0.0
                for i, kv in enumerate(k):
                    xx = x + i - r
                    if x0 <= xx < x1:
                        acc += kv * v[row + xx]
                tmp[row + x] = acc
        res = [0.0] * (w * h)
        for y in range(max(y0 - r, 0), min(y1 + r, h)):
            for x in range(max(x0 - r, 0), min(x1 + r, w)):
                acc = 0.0
                for i, kv in enumerate(k):
                    yy = y + i - r
                    if y0 <= yy < y1:
                        acc += kv * tmp[yy * w + x]
                res[y * w + x] = acc
        out.append(res)
    return out


def render(scene, path):
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(path, check_existing=False)
    w, h = img.size
    px = list(img.pixels[:])
    bpy.data.images.remove(img)
    return w, h, px


def linear_to_srgb(c):
    c = min(max(c, 0.0), 1.0)
    return c * 12.92 if c <= 0.0031308 else 1.055 * c ** (1 / 2.4) - 0.055


def write_comparison(path, w, h, rs, s_o, s_c, prop, props_c, gains):
    """A 2x2 image of the rendered rectangle: our shadow matte | Cycles' (top, white = opaque),
    our prop | Cycles' (bottom, over grey)."""
    x0, x1 = int(rs.border_min_x * w), int(rs.border_max_x * w)
    y0, y1 = int(rs.border_min_y * h), int(rs.border_max_y * h)
    cw, ch = max(x1 - x0, 1), max(y1 - y0, 1)
    img = bpy.data.images.new("compare", 2 * cw, 2 * ch, alpha=True)
    px = [0.0] * (4 * cw * ch * 4)

    def put(tx, ty, x, y, rgb):
        i = (((ty * ch + y) * 2 * cw) + tx * cw + x) * 4
        px[i:i + 4] = [rgb[0], rgb[1], rgb[2], 1.0]

    for y in range(ch):
        for x in range(cw):
            j = (y0 + y) * w + x0 + x
            put(0, 1, x, y, [s_o[j]] * 3)
            put(1, 1, x, y, [s_c[j]] * 3)
            a = prop[j * 4 + 3]
            ours = [srgb_to_linear(prop[j * 4 + c]) * a + 0.2 * (1 - a) for c in range(3)]
            ac = props_c[j * 4 + 3]
            theirs = [gains[c] * props_c[j * 4 + c] + 0.2 * (1 - ac) for c in range(3)]
            put(0, 0, x, y, [linear_to_srgb(v) for v in ours])
            put(1, 0, x, y, [linear_to_srgb(v) for v in theirs])
    img.pixels[:] = px
    img.filepath_raw = path
    img.file_format = "PNG"
    img.save()
    bpy.data.images.remove(img)


# The differences image's full scale: a shadow-opacity difference of this much, a prop brightness
# ratio of 1 + this (or its inverse), is full red or blue.
DIFF_FULL_SCALE = 0.25


def write_differences(path, w, h, rs, s_o, s_c, excluded, prop, props_c, gains):
    """A 2x1 image of the rendered rectangle: left the shadow mattes' difference, right the
    props' luminance ratio (both: red where ours is darker or more opaque, blue where Cycles'
    is, black where they agree; grey where a prop hides the shadow, or where only one has a
    prop)."""
    x0, x1 = int(rs.border_min_x * w), int(rs.border_max_x * w)
    y0, y1 = int(rs.border_min_y * h), int(rs.border_max_y * h)
    cw, ch = max(x1 - x0, 1), max(y1 - y0, 1)
    img = bpy.data.images.new("differences", 2 * cw, ch, alpha=True)
    px = [0.0, 0.0, 0.0, 1.0] * (2 * cw * ch)

    def put(tx, x, y, t):
        # t in [-1, 1]: negative red (ours darker / more opaque), positive blue; None grey.
        i = ((y * 2 * cw) + tx * cw + x) * 4
        rgb = [0.3, 0.3, 0.3] if t is None else [max(-t, 0.0), 0.0, max(t, 0.0)]
        px[i:i + 4] = [rgb[0], rgb[1], rgb[2], 1.0]

    def clamp1(v):
        return max(-1.0, min(1.0, v))

    for y in range(ch):
        for x in range(cw):
            j = (y0 + y) * w + x0 + x
            put(0, x, y, None if excluded[j] else clamp1((s_c[j] - s_o[j]) / DIFF_FULL_SCALE))
            a, ac = prop[j * 4 + 3], props_c[j * 4 + 3]
            if a >= FULL_ALPHA and ac >= FULL_ALPHA:
                lo = sum(LUMA[c] * srgb_to_linear(prop[j * 4 + c]) for c in range(3))
                lc = sum(LUMA[c] * gains[c] * props_c[j * 4 + c] / ac for c in range(3))
                t = math.log(max(lo, 1e-6) / max(lc, 1e-6)) / math.log(1 + DIFF_FULL_SCALE)
                put(1, x, y, clamp1(t))
            elif a >= MASK_ALPHA or ac >= MASK_ALPHA:
                put(1, x, y, None)
    img.pixels[:] = px
    img.filepath_raw = path
    img.file_format = "PNG"
    img.save()
    bpy.data.images.remove(img)


def main():
    scene_path, layers, opts = parse_args()
    doc, scene = blender_import.setup_scene(scene_path)
    # The photo's exposure and white balance, which the renderer puts on the props' radiance:
    # the camera's response, applied to Cycles' render as the photo's camera would.
    sun_extras = next(n for n in doc["nodes"] if n.get("name") == "sun")["extras"]
    gains = sun_extras.get("exposure", [1.0, 1.0, 1.0])
    k = 100 // opts["percent"]

    pw, ph, prop = downsample(*load_layer(os.path.join(layers, "prop.png")), k)
    sw, sh, shadow = downsample(*load_layer(os.path.join(layers, "shadow.png")), k)
    assert (pw, ph) == (sw, sh), "prop.png and shadow.png differ in size"
    w, h = pw, ph

    # The rectangle the layers cover, grown by a margin (rows bottom-up, as Blender's border).
    xs, ys = [], []
    for y in range(h):
        for x in range(w):
            i = (y * w + x) * 4
            if prop[i + 3] > 0.0 or shadow[i] > 0.0:
                xs.append(x)
                ys.append(y)
    if not xs:
        sys.exit("the layers are empty: nothing to compare")
    mx = MARGIN_FRACTION * (max(xs) - min(xs) + 1)
    my = MARGIN_FRACTION * (max(ys) - min(ys) + 1)
    render_settings = scene.render
    render_settings.resolution_percentage = opts["percent"]
    render_settings.use_border = True
    render_settings.use_crop_to_border = False
    render_settings.border_min_x = max(0.0, (min(xs) - mx) / w)
    render_settings.border_max_x = min(1.0, (max(xs) + 1 + mx) / w)
    render_settings.border_min_y = max(0.0, (min(ys) - my) / h)
    render_settings.border_max_y = min(1.0, (max(ys) + 1 + my) / h)
    render_settings.threads_mode = "FIXED"
    render_settings.threads = 2
    render_settings.image_settings.file_format = "OPEN_EXR"
    render_settings.image_settings.color_depth = "32"
    scene.cycles.samples = opts["samples"]
    scene.cycles.use_denoising = False
    # The renderer's pixels are box-filtered (its MSAA resolve averages the samples inside each
    # pixel; its textures are mip-mapped to the pixel's footprint): Cycles' default 1.5-pixel
    # Blackman-Harris filter would blur the prop's edges and its texture's grain over the
    # neighbours instead, a difference of the film, not of the light.
    scene.cycles.pixel_filter_type = "BOX"
    scene.cycles.filter_width = PIXEL_FILTER_WIDTH_PX
    scene.view_settings.view_transform = "Standard"

    ground = next(o for o in scene.objects if o.name.split(".")[0] == "ground")
    out = opts["out"] or os.path.join(os.path.abspath(layers), "cycles")
    os.makedirs(out, exist_ok=True)
    ground.visible_camera = False
    cw, ch, props_c = render(scene, os.path.join(out, "cycles-prop.exr"))
    ground.visible_camera = True
    cw2, ch2, catcher = render(scene, os.path.join(out, "cycles-shadow.exr"))
    if (cw, ch) != (w, h) or (cw2, ch2) != (w, h):
        sys.exit(f"Cycles rendered {cw}x{ch}, the layers are {w}x{h}")
    # The camera's look blurred our props and shadows to the photo's sharpness before the layers
    # were written: Cycles' render gets the same blur (premultiplied colour and alpha, the
    # catcher's alpha), so that both go through the same camera.
    sigma = doc["cameras"][0]["extras"].get("look_blur_sigma_px", 0.0) / k
    box = (int(render_settings.border_min_x * w), int(render_settings.border_min_y * h),
           int(math.ceil(render_settings.border_max_x * w)),
           int(math.ceil(render_settings.border_max_y * h)))
    if sigma > 0.0:
        planes = blur_planes(w, h, [props_c[c::4] for c in range(4)] + [catcher[3::4]], sigma,
                             box)
        for c in range(4):
            props_c[c::4] = planes[c]
        catcher[3::4] = planes[4]

    # Prop mask and colour.
    inter = union = 0
    diff = ref = 0.0
    lum_o = lum_c = 0.0
    n_col = 0
    exclude = [False] * (w * h)
    for j in range(w * h):
        i = j * 4
        ao, ac = prop[i + 3], props_c[i + 3]
        mo, mc = ao >= MASK_ALPHA, ac >= MASK_ALPHA
        inter += mo and mc
        union += mo or mc
        if ao >= PROP_EXCLUDE_ALPHA or ac >= PROP_EXCLUDE_ALPHA:
            exclude[j] = True
        if ao >= FULL_ALPHA and ac >= FULL_ALPHA:
            co = [srgb_to_linear(prop[i + c]) for c in range(3)]
            cc = [gains[c] * props_c[i + c] / ac for c in range(3)]
            diff += sum(abs(co[c] - cc[c]) for c in range(3))
            ref += sum(cc)
            lum_o += sum(LUMA[c] * co[c] for c in range(3))
            lum_c += sum(LUMA[c] * cc[c] for c in range(3))
            n_col += 1
    # The same over 3x3 box means of both props (premultiplied colour and alpha), where both
    # cover the whole 3x3 neighbourhood: what is left of the difference without the texture's
    # grain and the outline's sub-pixel placement, i.e. the shading's (a diagnostic).
    a_o = box3(w, h, [prop[j * 4 + 3] for j in range(w * h)])
    a_c = box3(w, h, [props_c[j * 4 + 3] for j in range(w * h)])
    c_o = [box3(w, h, [srgb_to_linear(prop[j * 4 + c]) * prop[j * 4 + 3] for j in range(w * h)])
           for c in range(3)]
    c_c = [box3(w, h, [gains[c] * props_c[j * 4 + c] for j in range(w * h)]) for c in range(3)]
    diff_s = ref_s = 0.0
    for j in range(w * h):
        if a_o[j] >= FULL_ALPHA and a_c[j] >= FULL_ALPHA:
            for c in range(3):
                diff_s += abs(c_o[c][j] / a_o[j] - c_c[c][j] / a_c[j])
                ref_s += c_c[c][j] / a_c[j]
    # Grow the excluded prop area by one pixel (anti-aliased edges).
    grown = exclude[:]
    for y in range(h):
        for x in range(w):
            if exclude[y * w + x]:
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        yy, xx = y + dy, x + dx
                        if 0 <= yy < h and 0 <= xx < w:
                            grown[yy * w + xx] = True

    s_o = box3(w, h, [shadow[j * 4] for j in range(w * h)])
    s_c = box3(w, h, [catcher[j * 4 + 3] for j in range(w * h)])
    t = opts["threshold"]
    s_inter = s_union = 0
    s_diff = 0.0
    s_n = 0
    for j in range(w * h):
        if grown[j]:
            continue
        a, b = s_o[j], s_c[j]
        s_inter += a >= t and b >= t
        s_union += a >= t or b >= t
        if a >= SHADOW_REGION_OPACITY or b >= SHADOW_REGION_OPACITY:
            s_diff += abs(a - b)
            s_n += 1

    write_comparison(os.path.join(out, "compare.png"), w, h, render_settings, s_o, s_c,
                     prop, props_c, gains)
    write_differences(os.path.join(out, "differences.png"), w, h, render_settings, s_o, s_c,
                      grown, prop, props_c, gains)

    def ratio(a, b):
        return a / b if b else float("nan")

    print("")
    print(f"cycles fidelity: {scene_path} ({w}x{h}, {opts['samples']} samples)")
    print(f"| shadow-matte IoU (>= {t}) | mean shadow-opacity difference | prop-mask IoU | "
          "mean colour difference on the prop | prop brightness ours/Cycles |")
    print("|---:|---:|---:|---:|---:|")
    print(f"| {ratio(s_inter, s_union):.3f} | {ratio(s_diff, s_n):.3f} | "
          f"{ratio(inter, union):.3f} | {100 * ratio(diff, ref):.1f} % | "
          f"{ratio(lum_o, lum_c):.3f} |")
    print(f"(shadow pixels compared: {s_n}; prop pixels compared: {n_col}; colour difference "
          f"of the 3x3-smoothed props: {100 * ratio(diff_s, ref_s):.1f} %; renders in {out})")


main()
