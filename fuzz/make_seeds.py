#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora under fuzz/corpus/<target>/ from the project's own
assets, plus small hand-made inputs that reach deep quickly (a two-bone skinned glTF as JSON
and as GLB, an OBJ arm with its skeleton). Run by fuzz/run; the corpus is not committed."""
import base64, json, os, shutil, struct, sys

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
corpus = os.path.join(root, "fuzz", "corpus")
assets = os.path.join(root, "assets")

def put(target, name, data):
    d = os.path.join(corpus, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())

def copy(target, path):
    with open(path, "rb") as f:
        put(target, os.path.basename(path), f.read())

def two_bone_gltf():
    """A bar of 8 vertices along Y skinned to two bones (root at 0, tip at 0.5), bind pose
    identity translations, one animation bending the tip."""
    pos, joints, weights = [], [], []
    for y in (0.0, 0.5, 1.0):
        for x, z in ((-0.05, -0.05), (0.05, -0.05), (0.05, 0.05), (-0.05, 0.05)):
            pos += [x, y, z]
            j = 0 if y < 0.25 else 1
            joints += [j, 0, 0, 0]
            weights += [1.0, 0.0, 0.0, 0.0]
    idx = []
    for ring in range(2):
        a, b = ring * 4, ring * 4 + 4
        for k in range(4):
            k2 = (k + 1) % 4
            idx += [a + k, a + k2, b + k, b + k, a + k2, b + k2]
    idx += [0, 2, 1, 0, 3, 2, 8, 9, 10, 8, 10, 11]
    ibm = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1,
           1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -0.5, 0, 1]
    times = [0.0, 1.0]
    rots = [0, 0, 0, 1, 0, 0, 0.3826834, 0.9238795]
    chunks = [struct.pack("<%df" % len(pos), *pos), struct.pack("<%dB" % len(joints), *joints),
              struct.pack("<%df" % len(weights), *weights), struct.pack("<%dH" % len(idx), *idx),
              struct.pack("<%df" % len(ibm), *ibm), struct.pack("<%df" % len(times), *times),
              struct.pack("<%df" % len(rots), *rots)]
    blob, views = b"", []
    for c in chunks:
        while len(blob) % 4:
            blob += b"\0"
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(c)})
        blob += c
    n = len(pos) // 3
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0, "scenes": [{"nodes": [0, 2]}],
        "nodes": [{"name": "root", "children": [1]},
                  {"name": "tip", "translation": [0, 0.5, 0]},
                  {"name": "bar", "mesh": 0, "skin": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2},
                                    "indices": 3}]}],
        "skins": [{"joints": [0, 1], "inverseBindMatrices": 4}],
        "animations": [{"name": "bend",
                        "channels": [{"sampler": 0, "target": {"node": 1, "path": "rotation"}}],
                        "samplers": [{"input": 5, "output": 6, "interpolation": "LINEAR"}]}],
        "bufferViews": views,
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": n, "type": "VEC3",
             "min": [-0.05, 0, -0.05], "max": [0.05, 1, 0.05]},
            {"bufferView": 1, "componentType": 5121, "count": n, "type": "VEC4"},
            {"bufferView": 2, "componentType": 5126, "count": n, "type": "VEC4"},
            {"bufferView": 3, "componentType": 5123, "count": len(idx), "type": "SCALAR"},
            {"bufferView": 4, "componentType": 5126, "count": 2, "type": "MAT4"},
            {"bufferView": 5, "componentType": 5126, "count": 2, "type": "SCALAR",
             "min": [0], "max": [1]},
            {"bufferView": 6, "componentType": 5126, "count": 2, "type": "VEC4"}],
    }
    embedded = dict(doc, buffers=[{"byteLength": len(blob), "uri":
        "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}])
    put("gltf", "two_bone.gltf", json.dumps(embedded, indent=1))
    js = json.dumps(dict(doc, buffers=[{"byteLength": len(blob)}])).encode()
    while len(js) % 4:
        js += b" "
    while len(blob) % 4:
        blob += b"\0"
    glb = (struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(js) + 8 + len(blob))
           + struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(blob), b"BIN\0")
           + blob)
    put("gltf", "two_bone.glb", glb)

ARM_OBJ = """# an arm: a box from x 0 to 20 (decimetres)
v 0 -1 -1
v 20 -1 -1
v 20 1 -1
v 0 1 -1
v 0 -1 1
v 20 -1 1
v 20 1 1
v 0 1 1
f 1 2 3 4
f 5 8 7 6
f 1 5 6 2
f 2 6 7 3
f 3 7 8 4
f 4 8 5 1
"""
ARM_SKELETON = """# name parent head tail
upper   -         0 0 0   10 0 0
forearm upper    10 0 0   20 0 0
"""

def main():
    shutil.rmtree(corpus, ignore_errors=True)
    copy("gltf", os.path.join(assets, "humanoid.glb"))
    two_bone_gltf()
    put("obj", "arm", ARM_OBJ + "\0" + ARM_SKELETON)
    with open(os.path.join(assets, "scenes", "stairs.obj")) as f:
        put("obj", "stairs", f.read() + "\0" + "step - 0 0 0  0 1 0\nrise step 0 1 0  0 2 0\n")
    copy("limits", os.path.join(assets, "humanoid.limits.toml"))
    copy("properties", os.path.join(assets, "humanoid.properties.toml"))
    put("names", "map.toml", '[bones]\nBip_Thigh_Left = "thigh_l"\npelvis = "own"\nspine = "chest"\n')
    for scene in sorted(os.listdir(os.path.join(assets, "scenes"))):
        if scene.endswith(".toml"):
            copy("scene", os.path.join(assets, "scenes", scene))
    # The world target reads choices from bytes: a few fixed patterns to start from.
    put("world", "zeros", bytes(64))
    put("world", "ramp", bytes(range(256)))
    put("world", "ones", bytes([1] * 200))
    print("seed corpora in", corpus)

if __name__ == "__main__":
    sys.exit(main())
