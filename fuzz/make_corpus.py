#!/usr/bin/env python3
"""Writes the seed corpora under fuzz/corpus/<target>/ from the shipped assets (assets/props,
assets/demo, examples/batch) plus a few tiny hand-made files. Rerun after changing the assets:
    python3 fuzz/make_corpus.py
Multi-file inputs use the format of fuzz/fuzz_targets/common.rs: MAIN, then `\\n--file:NAME\\n`
and that file's bytes for each extra file."""
import base64, json, os, struct, zlib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "fuzz", "corpus")
MARK = b"\n--file:"


def read(rel):
    with open(os.path.join(ROOT, rel), "rb") as f:
        return f.read()


def write(target, name, data):
    d = os.path.join(OUT, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def bundle(main, files):
    out = main
    for name, data in files:
        out += MARK + name.encode() + b"\n" + data
    return out


def png(w, h, rgba):
    """A tiny RGBA8 PNG."""
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    raw = b"".join(b"\0" + bytes(rgba[y * w * 4:(y + 1) * w * 4]) for y in range(h))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


TINY_PNG = png(2, 2, [255, 0, 0, 255, 0, 255, 0, 255, 0, 0, 255, 255, 255, 255, 255, 128])


def glb_parts(glb):
    """(JSON dict, BIN bytes) of a GLB."""
    jlen = struct.unpack("<I", glb[12:16])[0]
    doc = json.loads(glb[20:20 + jlen])
    rest = glb[20 + jlen:]
    blob = b""
    if len(rest) >= 8:
        blen = struct.unpack("<I", rest[:4])[0]
        blob = rest[8:8 + blen]
    return doc, blob


def make_glb(doc, blob):
    j = json.dumps(doc, separators=(",", ":")).encode()
    j += b" " * (-len(j) % 4)
    blob += b"\0" * (-len(blob) % 4)
    body = struct.pack("<II", len(j), 0x4E4F534A) + j
    if blob:
        body += struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def triangle(with_normals, indexed, strip=False):
    """A one-triangle (or two-triangle strip) glTF document and its buffer."""
    pos = [0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0] if strip else [0, 0, 0, 1, 0, 0, 0, 1, 0]
    n = len(pos) // 3
    buf = struct.pack(f"<{len(pos)}f", *pos)
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": len(buf)}]
    acc = [{"bufferView": 0, "componentType": 5126, "count": n, "type": "VEC3",
            "min": [0, 0, 0], "max": [1, 1, 0]}]
    attrs = {"POSITION": 0}
    if with_normals:
        nb = struct.pack(f"<{3 * n}f", *([0, 0, 1] * n))
        views.append({"buffer": 0, "byteOffset": len(buf), "byteLength": len(nb)})
        acc.append({"bufferView": len(views) - 1, "componentType": 5126, "count": n, "type": "VEC3"})
        attrs["NORMAL"] = len(acc) - 1
        buf += nb
    prim = {"attributes": attrs, "mode": 5 if strip else 4}
    if indexed:
        ib = struct.pack(f"<{n}H", *range(n)) + b"\0" * (n % 2 * 2)
        views.append({"buffer": 0, "byteOffset": len(buf), "byteLength": 2 * n})
        acc.append({"bufferView": len(views) - 1, "componentType": 5123, "count": n, "type": "SCALAR"})
        prim["indices"] = len(acc) - 1
        buf += ib
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0, "scale": [1, 2, 1]}], "meshes": [{"primitives": [prim]}],
           "accessors": acc, "bufferViews": views, "buffers": [{"byteLength": len(buf)}]}
    return doc, buf


def gltf_json(doc):
    return json.dumps(doc, separators=(",", ":")).encode()


def main():
    # --- glb: the shipped props and tiny triangles.
    for name in ["chair", "cone", "crate"]:
        write("glb", f"{name}.glb", read(f"assets/props/{name}.glb"))
    doc, buf = triangle(True, True)
    write("glb", "triangle.glb", make_glb(doc, buf))
    doc, buf = triangle(False, False, strip=True)
    write("glb", "strip-flat.glb", make_glb(doc, buf))

    # --- gltf: the shipped props as .gltf + .bin, a data-URI buffer, a texture file.
    for name in ["chair", "cone"]:
        doc, blob = glb_parts(read(f"assets/props/{name}.glb"))
        doc["buffers"][0]["uri"] = "model.bin"
        write("gltf", f"{name}.gltf", bundle(gltf_json(doc), [("model.bin", blob)]))
    doc, buf = triangle(True, True)
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(buf).decode()
    write("gltf", "triangle-data-uri.gltf", gltf_json(doc))
    doc, buf = triangle(False, True)
    doc["buffers"][0]["uri"] = "tri%20angle.bin"
    doc["meshes"][0]["primitives"][0]["material"] = 0
    doc["materials"] = [{"pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.5, 0.2, 1.0],
                                                  "baseColorTexture": {"index": 0}}}]
    doc["textures"] = [{"source": 0}]
    doc["images"] = [{"uri": "tex/t.png"}]
    write("gltf", "triangle-texture.gltf",
          bundle(gltf_json(doc), [("tri angle.bin", buf), ("tex/t.png", TINY_PNG)]))

    # --- obj: the shipped props with their materials (crate with a tiny texture), and a quad.
    write("obj", "chair.obj", bundle(read("assets/props/chair.obj"),
                                     [("chair.mtl", read("assets/props/chair.mtl"))]))
    write("obj", "crate.obj", bundle(read("assets/props/crate.obj"),
                                     [("crate.mtl", read("assets/props/crate.mtl")),
                                      ("crate.png", TINY_PNG)]))
    quad = (b"mtllib q.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
            b"vn 0 0 1\nusemtl m\nf -4/-4/1 -3/-3/1 -2/-2/1 -1/-1/1\n")
    write("obj", "quad.obj", bundle(quad, [("q.mtl", b"newmtl m\nKd 0.5 0.25 1\nd 0.5\nmap_Kd -s 1 1 1 t.png\n"),
                                           ("t.png", TINY_PNG)]))
    write("obj", "bare.obj", b"v 0 0 0\nv 1 0 0\nv 0 2 0\nf 1 2 3\n")

    # --- objects: plain lists and COCO.
    write("objects", "vtest.objects.json", read("assets/demo/vtest.objects.json"))
    kp = [[100 + i, 50 + 10 * i, 0.9] for i in range(17)]
    write("objects", "plain-keypoints.json", json.dumps(
        [{"class": "person", "bbox_px": [80, 40, 140, 230], "score": 0.93, "keypoints": kp,
          "upright_ratio": 1.0, "usable": True},
         {"class": "car", "bbox": [300, 200, 700, 420], "usable": False, "reason": "cut by the frame"}],
        indent=1).encode())
    write("objects", "objects-key.json", json.dumps(
        {"objects": [{"class": "pedestrian", "bbox": [10, 20, 30, 90]}]}).encode())
    write("objects", "coco.json", json.dumps(
        {"images": [{"id": 1, "width": 4000, "height": 3000}],
         "annotations": [{"image_id": 1, "bbox": [100, 200, 50, 160], "category_id": 1, "score": 0.8,
                          "keypoints": [v for p in kp for v in (p[0], p[1], 2)]},
                         {"image_id": 1, "bbox": [900, 1000, 400, 200], "category_id": 3},
                         {"image_id": 1, "bbox": [5, 5, 10, 10], "category_id": 18}]}).encode())
    write("objects", "coco-list.json", json.dumps(
        [{"bbox": [1, 2, 3, 4], "category_id": 1}]).encode())

    # --- manifest: first byte 0 = JSON Lines, 1 = CSV.
    write("manifest", "manifest.jsonl", b"\0" + read("examples/batch/manifest.jsonl"))
    write("manifest", "manifest.csv", b"\1" + read("examples/batch/manifest.csv"))
    write("manifest", "settings.jsonl", b"\0" + json.dumps(
        {"photo": "p.jpg", "prop": "c.glb", "height": "native", "camera_height": "x0.8",
         "prior": ["person=1.70,0.09", "car=1.6,0.2"], "method": "hoiem", "roll": -2.5,
         "focal_35mm": 28, "principal_point": "320,240", "layers": "L", "max_pixels": 1000000,
         "shadow_softness": 0.3, "place": 2}).encode() + b"\n")


if __name__ == "__main__":
    main()
