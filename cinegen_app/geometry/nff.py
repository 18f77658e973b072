"""The NFF reader (both dialects), registered as a trimesh loader so that `trimesh.load("x.nff")` works.

No library reads NFF, so this is written by hand:

- Sense8 / WorldToolKit NFF (starts with ``nff``): ``version``, then per object a name, a
  vertex count, vertices ``x y z [...]``, a polygon count and polygons
  ``n i0 .. i(n-1) [0xRRGGBB] [both]``;
- Eric Haines' NFF (SPD, https://github.com/erich666/StandardProceduralDatabases): ``f r g b ...``
  fill colour, ``p n`` polygon followed by n vertex lines, ``pp n`` patch (vertex and
  normal), ``s x y z radius`` sphere, ``c`` cone/cylinder (two lines ``x y z radius``);
  viewpoint, light and background lines are skipped.

Errors name the source and line (`NFFError`, a ValueError).
"""

from __future__ import annotations

import numpy as np
import trimesh

class NFFError(ValueError):
    pass


def _strip_comment(line: str) -> str:
    for marker in ("//", "#"):
        i = line.find(marker)
        if i >= 0:
            line = line[:i]
    return line.strip()


def _parse_hex_color(tok: str) -> tuple[int, int, int] | None:
    t = tok.lower()
    if not t.startswith("0x"):
        return None
    try:
        v = int(t, 16)
    except ValueError:
        return None
    if len(t) <= 5:  # 0xRGB, 4 bits a channel
        return (((v >> 8) & 0xF) * 17, ((v >> 4) & 0xF) * 17, (v & 0xF) * 17)
    return ((v >> 16) & 0xFF, (v >> 8) & 0xFF, v & 0xFF)


def read_nff(text: str, source: str = "<nff>") -> trimesh.Trimesh:
    """Parse NFF text (Sense8 or Haines dialect) into one triangle mesh with face colours."""
    lines = [(_strip_comment(raw), n) for n, raw in enumerate(text.splitlines(), 1)]
    lines = [(l, n) for l, n in lines if l]
    if not lines:
        raise NFFError(f"{source}: empty NFF file")
    if lines[0][0].split()[0].lower() == "nff":
        return _read_nff_sense8(lines[1:], source)
    return _read_nff_haines(lines, source)


def _build(verts: list, faces: list, colors: list, source: str) -> trimesh.Trimesh:
    if not faces:
        raise NFFError(f"{source}: no polygons")
    V = np.asarray(verts, dtype=float).reshape(-1, 3)
    F = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    m = trimesh.Trimesh(vertices=V, faces=F, process=False)
    C = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
    m.visual.face_colors = np.hstack([C, np.full((len(C), 1), 255, dtype=np.uint8)])
    return m


def _fan(idx: list[int]) -> list[tuple[int, int, int]]:
    return [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]


def _read_nff_sense8(lines: list[tuple[str, int]], source: str) -> trimesh.Trimesh:
    verts: list = []
    faces: list = []
    colors: list = []
    i = 0
    default = (200, 200, 200)

    def err(n, msg):
        return NFFError(f"{source}:{n}: {msg}")

    if i < len(lines) and lines[i][0].split()[0].lower() == "version":
        i += 1
    while i < len(lines):
        # an object: name, vertex count, vertices, polygon count, polygons
        toks = lines[i][0].split()
        if not _is_int(toks[0]) or len(toks) > 1:
            i += 1  # object name
            if i >= len(lines):
                break
            toks = lines[i][0].split()
        if not _is_int(toks[0]):
            raise err(lines[i][1], f"expected a vertex count, got {toks[0]!r}")
        nv = int(toks[0])
        i += 1
        offset = len(verts)
        for _ in range(nv):
            if i >= len(lines):
                raise err(lines[-1][1], "file ends inside the vertex list")
            t, n = lines[i]
            vals = t.split()
            try:
                verts.append([float(v) for v in vals[:3]])
            except ValueError:
                raise err(n, f"bad vertex {t!r}") from None
            if len(vals) < 3:
                raise err(n, f"bad vertex {t!r}")
            i += 1
        if i >= len(lines):
            raise err(lines[-1][1], "missing polygon count")
        t, n = lines[i]
        if not _is_int(t.split()[0]):
            raise err(n, f"expected a polygon count, got {t!r}")
        npoly = int(t.split()[0])
        i += 1
        for _ in range(npoly):
            if i >= len(lines):
                raise err(lines[-1][1], "file ends inside the polygon list")
            t, n = lines[i]
            vals = t.split()
            k = int(vals[0])
            try:
                idx = [int(v) + offset for v in vals[1:1 + k]]
            except ValueError:
                raise err(n, f"bad polygon {t!r}") from None
            if len(idx) != k or k < 3 or max(idx) >= len(verts) or min(idx) < offset:
                raise err(n, f"bad polygon {t!r}")
            col = default
            both = False
            for extra in vals[1 + k:]:
                c = _parse_hex_color(extra)
                if c is not None:
                    col = c
                elif extra.lower() == "both":
                    both = True
            tris = _fan(idx)
            faces.extend(tris)
            colors.extend([col] * len(tris))
            if both:
                faces.extend([(a, c, b) for a, b, c in tris])
                colors.extend([col] * len(tris))
            i += 1
    return _build(verts, faces, colors, source)


def _read_nff_haines(lines: list[tuple[str, int]], source: str) -> trimesh.Trimesh:
    verts: list = []
    faces: list = []
    colors: list = []
    col = (200, 200, 200)
    i = 0

    def floats(t, n, count):
        vals = t.split()
        try:
            out = [float(v) for v in vals[:count]]
        except ValueError:
            raise NFFError(f"{source}:{n}: bad numbers {t!r}") from None
        if len(out) < count:
            raise NFFError(f"{source}:{n}: expected {count} numbers, got {t!r}")
        return out

    def add_mesh(m: trimesh.Trimesh):
        off = len(verts)
        verts.extend(m.vertices.tolist())
        faces.extend((m.faces + off).tolist())
        colors.extend([col] * len(m.faces))

    while i < len(lines):
        t, n = lines[i]
        toks = t.split()
        cmd = toks[0].lower()
        if cmd == "f":
            rgb = floats(" ".join(toks[1:]), n, 3)
            col = tuple(int(round(255 * min(max(c, 0.0), 1.0))) for c in rgb)  # type: ignore[assignment]
            i += 1
        elif cmd in ("p", "pp"):
            if len(toks) < 2 or not _is_int(toks[1]):
                raise NFFError(f"{source}:{n}: polygon needs a vertex count")
            k = int(toks[1])
            if k < 3:
                raise NFFError(f"{source}:{n}: a polygon needs at least 3 vertices")
            if i + k > len(lines) - 1:
                raise NFFError(f"{source}:{n}: file ends inside the polygon")
            off = len(verts)
            for j in range(k):
                vt, vn = lines[i + 1 + j]
                verts.append(floats(vt, vn, 3))
            tris = _fan(list(range(off, off + k)))
            faces.extend(tris)
            colors.extend([col] * len(tris))
            i += 1 + k
        elif cmd == "s":
            x, y, z, r = floats(" ".join(toks[1:]), n, 4)
            s = trimesh.creation.icosphere(subdivisions=2, radius=r)
            s.apply_translation([x, y, z])
            add_mesh(s)
            i += 1
        elif cmd == "c":
            if i + 2 > len(lines) - 1:
                raise NFFError(f"{source}:{n}: cone needs two lines")
            b = floats(*lines[i + 1], 4)
            a = floats(*lines[i + 2], 4)
            add_mesh(_frustum(np.array(b[:3]), b[3], np.array(a[:3]), a[3]))
            i += 3
        elif cmd == "v":  # viewpoint block: from, at, up, angle, hither, resolution
            i += 1
            while i < len(lines) and lines[i][0].split()[0].lower() in (
                    "from", "at", "up", "angle", "hither", "resolution"):
                i += 1
        elif cmd in ("b", "l", "from", "at", "up", "angle", "hither", "resolution"):
            i += 1
        else:
            raise NFFError(f"{source}:{n}: unknown NFF command {toks[0]!r}")
    return _build(verts, faces, colors, source)


def _frustum(p_base, r_base, p_apex, r_apex, sections: int = 24) -> trimesh.Trimesh:
    """A closed truncated cone between two points (radii may differ; one may be 0)."""
    v = p_apex - p_base
    length = float(np.linalg.norm(v))
    if length < 1e-12:
        raise NFFError("degenerate cone")
    ang = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)
    V = np.vstack([ring * abs(r_base), ring * abs(r_apex) + [0, 0, length], [[0, 0, 0], [0, 0, length]]])
    F = []
    nb = sections
    for k in range(sections):
        k2 = (k + 1) % sections
        F += [(k, k2, nb + k2), (k, nb + k2, nb + k)]
        F += [(2 * nb, k2, k), (2 * nb + 1, nb + k, nb + k2)]
    m = trimesh.Trimesh(V, np.array(F), process=True)
    T = trimesh.geometry.align_vectors([0, 0, 1], v / length)
    T[:3, 3] = p_base
    m.apply_transform(T)
    return m


def _is_int(tok: str) -> bool:
    try:
        int(tok)
        return True
    except ValueError:
        return False


def _trimesh_loader(file_obj, file_type=None, resolver=None, **kwargs) -> dict:
    """trimesh's loader interface: the keyword arguments of the Trimesh of an NFF file."""
    data = file_obj.read()
    text = data.decode("utf-8", errors="replace") if isinstance(data, bytes) else str(data)
    mesh = read_nff(text, source=str(getattr(file_obj, "name", "<nff>")))
    return {"vertices": mesh.vertices, "faces": mesh.faces, "face_colors": mesh.visual.face_colors,
            "process": False}


trimesh.exchange.load.mesh_loaders.setdefault("nff", _trimesh_loader)
