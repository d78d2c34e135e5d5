#!/usr/bin/env python3
"""Midpoint-subdivides every triangle of a skinned GLB into four, N times (docs/gltf.md's bake
sizes use it to make a 98,000-vertex copy of assets/gltf/figure.glb).

    python3 tools/subdivide_glb.py IN.glb OUT.glb [TIMES=2]

Reads a GLB whose primitives have float POSITION (and optionally NORMAL), JOINTS_0 (unsigned byte
or short), float WEIGHTS_0, and indices; no morph targets, no sparse accessors. Each edge gets one
new vertex: position and normal averaged (normal renormalised), the two ends' influences merged
(the four largest kept, renormalised). Other attributes are dropped; materials, skins, nodes and
animations are kept as they are. Standard library only.
"""
import json
import struct
import sys

FLOAT, UBYTE, USHORT, UINT = 5126, 5121, 5123, 5125
SIZE = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
FMT = {5121: 'B', 5123: 'H', 5125: 'I', 5126: 'f'}
WIDTH = {'SCALAR': 1, 'VEC2': 2, 'VEC3': 3, 'VEC4': 4, 'MAT4': 16}


def read_glb(path):
    data = open(path, 'rb').read()
    magic, _, _ = struct.unpack_from('<4sII', data, 0)
    if magic != b'glTF':
        sys.exit(f'{path}: not a GLB')
    at, doc, binary = 12, None, b''
    while at < len(data):
        size, kind = struct.unpack_from('<II', data, at)
        chunk = data[at + 8:at + 8 + size]
        if kind == 0x4E4F534A:
            doc = json.loads(chunk)
        elif kind == 0x004E4942:
            binary = chunk
        at += 8 + size
    return doc, binary


def read_accessor(doc, binary, index):
    a = doc['accessors'][index]
    v = doc['bufferViews'][a['bufferView']]
    n, width, ct = a['count'], WIDTH[a['type']], a['componentType']
    stride = v.get('byteStride', 0) or SIZE[ct] * width
    start = v.get('byteOffset', 0) + a.get('byteOffset', 0)
    out = []
    for i in range(n):
        out.append(list(struct.unpack_from('<' + FMT[ct] * width, binary, start + i * stride)))
    return out


class Writer:
    def __init__(self, binary):
        self.bin = bytearray(binary)
        self.views, self.accessors = [], []

    def add(self, rows, ct, kind, target=None, bounds=False):
        while len(self.bin) % 4:
            self.bin.append(0)
        offset = len(self.bin)
        for r in rows:
            self.bin += struct.pack('<' + FMT[ct] * len(r), *r)
        view = {'buffer': 0, 'byteOffset': offset, 'byteLength': len(self.bin) - offset}
        if target:
            view['target'] = target
        self.views.append(view)
        acc = {'bufferView': None, 'componentType': ct, 'count': len(rows), 'type': kind}
        if bounds:
            acc['min'] = [min(r[c] for r in rows) for c in range(len(rows[0]))]
            acc['max'] = [max(r[c] for r in rows) for c in range(len(rows[0]))]
        self.accessors.append(acc)
        return len(self.accessors) - 1, len(self.views) - 1


def subdivide(pos, nrm, jnt, wts, tris):
    edge = {}
    pos, nrm, jnt, wts = [list(p) for p in pos], [list(n) for n in nrm], [list(j) for j in jnt], [list(w) for w in wts]

    def mid(a, b):
        key = (min(a, b), max(a, b))
        if key in edge:
            return edge[key]
        pos.append([(pos[a][c] + pos[b][c]) / 2 for c in range(3)])
        if nrm:
            n = [nrm[a][c] + nrm[b][c] for c in range(3)]
            length = sum(x * x for x in n) ** 0.5 or 1.0
            nrm.append([x / length for x in n])
        if jnt:
            infl = {}
            for v in (a, b):
                for j, w in zip(jnt[v], wts[v]):
                    infl[j] = infl.get(j, 0.0) + w / 2
            best = sorted(infl.items(), key=lambda kv: -kv[1])[:4]
            total = sum(w for _, w in best) or 1.0
            best += [(0, 0.0)] * (4 - len(best))
            jnt.append([j for j, _ in best])
            wts.append([w / total for _, w in best])
        edge[key] = len(pos) - 1
        return edge[key]

    out = []
    for t in range(0, len(tris), 3):
        a, b, c = tris[t], tris[t + 1], tris[t + 2]
        ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
        out += [a, ab, ca, ab, b, bc, ca, bc, c, ab, bc, ca]
    return pos, nrm, jnt, wts, out


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    times = int(sys.argv[3]) if len(sys.argv) == 4 else 2
    doc, binary = read_glb(sys.argv[1])
    w = Writer(binary)
    base_views, base_accessors = len(doc['bufferViews']), len(doc['accessors'])
    for mesh in doc['meshes']:
        for p in mesh['primitives']:
            at = p['attributes']
            pos = read_accessor(doc, binary, at['POSITION'])
            nrm = read_accessor(doc, binary, at['NORMAL']) if 'NORMAL' in at else []
            jnt = read_accessor(doc, binary, at['JOINTS_0']) if 'JOINTS_0' in at else []
            wts = read_accessor(doc, binary, at['WEIGHTS_0']) if 'WEIGHTS_0' in at else []
            tris = [i[0] for i in read_accessor(doc, binary, p['indices'])]
            for _ in range(times):
                pos, nrm, jnt, wts, tris = subdivide(pos, nrm, jnt, wts, tris)
            new = {}
            new['POSITION'] = w.add(pos, FLOAT, 'VEC3', 34962, True)
            if nrm:
                new['NORMAL'] = w.add(nrm, FLOAT, 'VEC3', 34962)
            if jnt:
                new['JOINTS_0'] = w.add(jnt, USHORT, 'VEC4', 34962)
                new['WEIGHTS_0'] = w.add(wts, FLOAT, 'VEC4', 34962)
            indices = w.add([[i] for i in tris], UINT, 'SCALAR', 34963)
            p['attributes'] = {k: base_accessors + v[0] for k, v in new.items()}
            p['indices'] = base_accessors + indices[0]
            p.pop('targets', None)
            print(f'{sys.argv[1]}: {len(pos)} vertices, {len(tris) // 3} triangles', file=sys.stderr)
    for i, acc in enumerate(w.accessors):
        acc['bufferView'] = base_views + i
    doc['bufferViews'] += w.views
    doc['accessors'] += w.accessors
    while len(w.bin) % 4:
        w.bin.append(0)
    doc['buffers'] = [{'byteLength': len(w.bin)}]
    text = json.dumps(doc, separators=(',', ':')).encode()
    text += b' ' * (-len(text) % 4)
    total = 12 + 8 + len(text) + 8 + len(w.bin)
    with open(sys.argv[2], 'wb') as f:
        f.write(struct.pack('<4sII', b'glTF', 2, total))
        f.write(struct.pack('<II', len(text), 0x4E4F534A) + text)
        f.write(struct.pack('<II', len(w.bin), 0x004E4942) + bytes(w.bin))


if __name__ == '__main__':
    main()
