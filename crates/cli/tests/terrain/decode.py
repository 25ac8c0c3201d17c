"""Decodes quantized-mesh-1.0 tiles with PyPI quantized-mesh-tile (an independent decoder,
for crates/cli/tests/terrain.rs).

Reads a JSON list of tiles on stdin, each {"path", "west", "south", "east", "north",
"gzipped", "normals"}, and prints a JSON list with, per tile: the header, u, v, the
dequantized vertices [lon, lat, height], the indices, the four edge lists, the number of
oct-encoded normals, each vertex in ECEF (metres, with the decoder's own LLH-to-ECEF) and
its distance to the bounding sphere's centre.
"""

import io
import gzip
import json
import math
import sys

from quantized_mesh_tile.llh_ecef import LLH2ECEF
from quantized_mesh_tile.terrain import TerrainTile


def decode(t):
    data = open(t["path"], "rb").read()
    if t["gzipped"]:
        data = gzip.decompress(data)
    tile = TerrainTile(west=t["west"], south=t["south"], east=t["east"], north=t["north"])
    f = io.BytesIO(data)
    tile.fromBytesIO(f, hasLighting=t["normals"])
    verts = tile.getVerticesCoordinates()
    h = tile.header
    c = (h["boundingSphereCenterX"], h["boundingSphereCenterY"], h["boundingSphereCenterZ"])
    ecef = [LLH2ECEF(lon, lat, z) for lon, lat, z in verts]
    return {
        "header": dict(h),
        "u": list(tile.u),
        "v": list(tile.v),
        "vertices": [list(p) for p in verts],
        "indices": list(tile.indices),
        "west": list(tile.westI),
        "south": list(tile.southI),
        "east": list(tile.eastI),
        "north": list(tile.northI),
        "normals": len(tile.vLight),
        "ecef": ecef,
        "sphere_distance": [math.dist(p, c) for p in ecef],
        "trailing_bytes": len(f.read()),
    }


json.dump([decode(t) for t in json.load(sys.stdin)], sys.stdout)
