# The finite-element reference of lungmps's lung-shape traction case: a real lung shape (a
# particle set of lungmps-voxelize, e.g. of the Learn2Reg expiration mask split into its two lungs)
# under a uniform outward traction, each lung's top fraction of its height held; linear, static.
#
#   python3 docs/calculix/lung_traction.py PARTICLES.vtu OUT_DIR [TRACTION_PA [TOP_FRACTION [SAMPLES [CLAMP]]]]
#       (defaults 1 Pa, 0.05, 400, cells) writes OUT_DIR/lung.inp, runs `ccx lung` there (Debian
#       calculix-ccx) and writes OUT_DIR/lung_traction_calculix.txt: the displacement (mm) at the
#       centres of SAMPLES cells of the free tissue, and "#: key value" lines (external_work_j,
#       volume_m3, load_virial_j, ...) that `lungmps-study --case fe_lung` reads beside them.
#
# The mesh is the particle set's own body: one quadratic hexahedron (C3D20R) per particle cell (a
# cube of the lattice spacing centred on the particle; the lattice must be axis-aligned), so the
# comparison is of the particle model with the continuum of the very staircase it discretises. Each
# label has its own nodes (the two lungs are separate bodies, as in lungmps), and only its largest
# face-connected body is meshed (a cell touching it by an edge or a corner alone would be a hinge,
# a mechanism; lungmps-study --case fe_lung leaves the same particles out). A cell whose particle
# lies within TOP_FRACTION of its label's superior extent (particle centres, the superior axis of
# the set's `superior_z`) is held, as lungmps's region `top_fraction` holds the particle. CLAMP says
# which nodes that fixes: `cells`, every node of a held cell - the clamp then reaches the faces the
# held cells share with free ones, half a cell below and beside the held particles (what a mirror
# clamp at the band's faces imitates: lungmps-study --mirror-clamp); `inner`, only the nodes no free
# cell touches - the held region is the held particles' own (what held particles, region `fixed`,
# are). On a band one or two cells thick (a lung's apex at 5-7 mm) the two differ by a rotation of
# the whole lung about its apex as large as a third of the answer's own. Every cell face without a
# cell of its own label beside it carries the pressure -T (an outward traction T) - the lung's
# pleural surface. Lung tissue E 780 Pa, nu 0.46.
#
# What it reports beside the samples: the external work W = sum F.u of the consistent nodal forces
# of that pressure (an 8-node face's corners -1/12, its mid-edge nodes 1/3 of T A n), and their
# virial (1/3) sum F.(x - c), which equals T V for a closed surface (the divergence theorem): the
# check that a particle model's load is the pressure it should be.
import math
import os
import re
import struct
import subprocess
import sys
import zlib

from static_cases import read_displacements

E, NU = 780.0, 0.46


def read_vtu(path):
    """The appended, zlib-compressed arrays of a lungmps .vtu: {name: (values, components)}."""
    b = open(path, "rb").read()
    head_end = b.index(b"<AppendedData")
    head = b[:head_end].decode("latin1")
    start = b.index(b"_", head_end) + 1
    fmt = {"Float64": "d", "Float32": "f", "Int64": "q", "UInt8": "B", "Int32": "i", "UInt32": "I"}
    out = {}
    for m in re.finditer(r"<DataArray([^>]*)>", head):
        attrs = dict(re.findall(r'(\w+)="([^"]*)"', m.group(1)))
        if attrs.get("format") != "appended":
            continue
        off = start + int(attrs["offset"])
        nb = struct.unpack_from("<I", b, off)[0]
        sizes = struct.unpack_from("<%dI" % nb, b, off + 12)
        p, raw = off + 12 + 4 * nb, b""
        for s in sizes:
            raw += zlib.decompress(b[p:p + s])
            p += s
        t = fmt[attrs["type"]]
        out[attrs.get("Name", "?")] = (struct.unpack("<%d%s" % (len(raw) // struct.calcsize(t), t), raw),
                                       int(attrs.get("NumberOfComponents", "1")))
    return out


# C3D20 node order as offsets in half cells: corners 1-4 (z-), 5-8 (z+), mid-edges 9-12, 13-16, 17-20.
ORDER = [(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0), (0, 0, 2), (2, 0, 2), (2, 2, 2), (0, 2, 2),
         (1, 0, 0), (2, 1, 0), (1, 2, 0), (0, 1, 0), (1, 0, 2), (2, 1, 2), (1, 2, 2), (0, 1, 2),
         (0, 0, 1), (2, 0, 1), (2, 2, 1), (0, 2, 1)]
# Faces (CalculiX P1-P6) by their outward direction and their 8 nodes (indices into ORDER).
FACES = {1: ((0, 0, -1), (0, 1, 2, 3, 8, 9, 10, 11)), 2: ((0, 0, 1), (4, 5, 6, 7, 12, 13, 14, 15)),
         3: ((0, -1, 0), (0, 1, 4, 5, 8, 12, 16, 17)), 4: ((1, 0, 0), (1, 2, 5, 6, 9, 13, 17, 18)),
         5: ((0, 1, 0), (2, 3, 6, 7, 10, 14, 18, 19)), 6: ((-1, 0, 0), (0, 3, 4, 7, 11, 15, 16, 19))}


def main():
    if len(sys.argv) < 3:
        sys.exit("lung_traction.py: usage PARTICLES.vtu OUT_DIR [TRACTION_PA [TOP_FRACTION [SAMPLES [CLAMP]]]]")
    vtu, work = sys.argv[1], sys.argv[2]
    T = float(sys.argv[3]) if len(sys.argv) > 3 else 1.0
    top = float(sys.argv[4]) if len(sys.argv) > 4 else 0.05
    nsamp = int(sys.argv[5]) if len(sys.argv) > 5 else 400
    clamp = sys.argv[6] if len(sys.argv) > 6 else "cells"
    if clamp not in ("cells", "inner"):
        sys.exit(f"lung_traction.py: CLAMP '{clamp}' is neither 'cells' nor 'inner'")
    a = read_vtu(vtu)
    dl = a["spacing_mm"][0][0]
    axes = a["lattice_axes"][0]
    if any(abs(axes[i] - (1.0 if i in (0, 4, 8) else 0.0)) > 1e-9 for i in range(9)):
        sys.exit(f"lung_traction.py: {vtu}: the lattice is not axis-aligned (lattice_axes {axes})")
    sup = a["superior_z"][0][0]
    pts, lab = a["Points"][0], a["label"][0]
    n = len(lab)
    xyz = [(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]) for i in range(n)]
    lo = [min(p[t] for p in xyz) for t in range(3)]
    idx = [tuple(int(round((p[t] - lo[t]) / dl)) for t in range(3)) for p in xyz]
    for i in range(n):
        if any(abs(lo[t] + idx[i][t] * dl - xyz[i][t]) > 1e-6 * dl for t in range(3)):
            sys.exit(f"lung_traction.py: {vtu}: particle {i} is off the lattice")
    # Only each label's largest face-connected body: a cell that touches it by an edge or a corner
    # alone would be a hinge, a mechanism of the mesh (the particle model keeps the same body:
    # verify::face_connected_body).
    cells = {(lab[i],) + idx[i]: i for i in range(n)}
    comp, best = {}, {}
    for start in range(n):
        if start in comp:
            continue
        comp[start], stack, members = start, [start], [start]
        while stack:
            i = stack.pop()
            for d, _ in FACES.values():
                j = cells.get((lab[i], idx[i][0] + d[0], idx[i][1] + d[1], idx[i][2] + d[2]))
                if j is not None and j not in comp:
                    comp[j] = start
                    stack.append(j)
                    members.append(j)
        if len(members) > len(best.get(lab[start], [])):
            best[lab[start]] = members
    keep = sorted(i for m in best.values() for i in m)
    dropped = n - len(keep)
    xyz, lab, idx = [xyz[i] for i in keep], [lab[i] for i in keep], [idx[i] for i in keep]
    n = len(keep)
    cells = {(lab[i],) + idx[i]: i for i in range(n)}
    hmin, hmax = {}, {}
    for i in range(n):
        h = sup * xyz[i][2]
        hmin[lab[i]] = min(hmin.get(lab[i], h), h)
        hmax[lab[i]] = max(hmax.get(lab[i], h), h)
    held = [sup * xyz[i][2] >= hmax[lab[i]] - top * (hmax[lab[i]] - hmin[lab[i]]) for i in range(n)]

    # Nodes per label on the grid of half cells; element i is particle i.
    nid, npos, els = {}, [], []
    for i in range(n):
        L, (ci, cj, ck) = lab[i], idx[i]
        e = []
        for (da, db, dc) in ORDER:
            key = (L, 2 * ci - 1 + da, 2 * cj - 1 + db, 2 * ck - 1 + dc)
            if key not in nid:
                nid[key] = len(npos) + 1
                npos.append(tuple(1e-3 * (lo[t] + 0.5 * dl * key[1 + t]) for t in range(3)))
            e.append(nid[key])
        els.append(e)
    fixed = {v for i in range(n) if held[i] for v in els[i]}
    if clamp == "inner":
        fixed -= {v for i in range(n) if not held[i] for v in els[i]}
    fixed = sorted(fixed)

    area = (1e-3 * dl) ** 2
    dload, loaded = [], []
    for i in range(n):  # the held cells' faces too: no work there, and the virial's surface is closed
        for f, (d, fn) in FACES.items():
            if (lab[i], idx[i][0] + d[0], idx[i][1] + d[1], idx[i][2] + d[2]) not in cells:
                dload.append(f"{i + 1}, P{f}, {-T:.9g}")
                loaded.append((i, d, fn))

    os.makedirs(work, exist_ok=True)
    out = ["*HEADING", f"lungmps: lung-shape traction, {vtu}, {n} cells of {dl} mm", "*NODE"]
    out += [f"{k}, {p[0]:.9g}, {p[1]:.9g}, {p[2]:.9g}" for k, p in enumerate(npos, 1)]
    out.append("*ELEMENT, TYPE=C3D20R, ELSET=LUNG")
    for e, nodes in enumerate(els, 1):
        out.append(f"{e}, " + ", ".join(str(v) for v in nodes[:15]) + ",")
        out.append(", ".join(str(v) for v in nodes[15:]))
    out += ["*MATERIAL, NAME=M", "*ELASTIC", f"{E}, {NU}", "*SOLID SECTION, ELSET=LUNG, MATERIAL=M", "*NSET, NSET=HELD"]
    out += [", ".join(str(v) for v in fixed[k:k + 12]) for k in range(0, len(fixed), 12)]
    out += ["*NSET, NSET=ALLN, GENERATE", f"1, {len(npos)}, 1", "*BOUNDARY", "HELD, 1, 3", "*STEP", "*STATIC", "*DLOAD"] + dload
    out += ["*NODE PRINT, NSET=ALLN", "U", "*END STEP"]
    open(os.path.join(work, "lung.inp"), "w").write("\n".join(out) + "\n")
    print(f"lung_traction.py: {n} cells ({dropped} off the face-connected bodies left out), {len(npos)} nodes, {len(fixed)} held, {len(dload)} loaded faces; running ccx",
          file=sys.stderr)
    subprocess.run(["ccx", "lung"], cwd=work, check=True, stdout=subprocess.DEVNULL)

    u = read_displacements(os.path.join(work, "lung.dat"))
    if len(u) != len(npos):
        sys.exit(f"lung_traction.py: {work}/lung.dat has {len(u)} displacements of {len(npos)} nodes")

    # External work and virial of the consistent nodal forces; c the centroid of the cells.
    c = [sum(p[t] for p in xyz) / n * 1e-3 for t in range(3)]
    work_j = virial = 0.0
    for i, d, fn in loaded:
        for k, node_index in enumerate(fn):
            w = -1.0 / 12 if k < 4 else 1.0 / 3
            v = els[i][node_index]
            F = [T * area * w * d[t] for t in range(3)]
            work_j += sum(F[t] * u[v][t] for t in range(3))
            virial += sum(F[t] * (npos[v - 1][t] - c[t]) for t in range(3)) / 3
    volume = n * (1e-3 * dl) ** 3
    # The net load on each label's free cells (N): what the held bands do not take.
    # And its moment (N m) about the centroid of the label's held cells (lungmps-study: about its
    # held particles'), the pressure acting at each face's centre.
    free_load, free_moment, band = {}, {}, {}
    for i in range(n):
        if held[i]:
            b = band.setdefault(lab[i], [0.0, 0.0, 0.0, 0])
            for t in range(3):
                b[t] += xyz[i][t]
            b[3] += 1
    for i, d, fn in loaded:
        if not held[i]:
            F = free_load.setdefault(lab[i], [0.0, 0.0, 0.0])
            M = free_moment.setdefault(lab[i], [0.0, 0.0, 0.0])
            b = band[lab[i]]
            r = [1e-3 * (xyz[i][t] + 0.5 * dl * d[t] - b[t] / b[3]) for t in range(3)]
            f = [T * area * d[t] for t in range(3)]
            for t in range(3):
                F[t] += f[t]
                M[t] += r[(t + 1) % 3] * f[(t + 2) % 3] - r[(t + 2) % 3] * f[(t + 1) % 3]

    # Samples: every k-th free cell in lattice order; the centre's displacement from its 20 nodes
    # (serendipity shape functions at the centre: corners -1/4, mid-edge nodes 1/4).
    free = [i for i in range(n) if not held[i]]
    stride = max(1, len(free) // nsamp)
    ref = os.path.join(work, "lung_traction_calculix.txt")
    umax = 0.0
    with open(ref, "w") as f:
        f.write(f"# CalculiX linear static, docs/calculix/lung_traction.py {os.path.basename(vtu)} ({n} cells of {dl} mm, "
                f"C3D20R, {len(npos)} nodes), outward traction {T} Pa, each label's top {top} of its height held ({clamp} clamp); "
                "samples at cell centres: x y z ux uy uz (mm)\n")
        for k, v in (("traction_pa", T), ("top_fraction", top), ("spacing_mm", dl), ("cells", n), ("dropped_cells", dropped),
                     ("held_cells", sum(held)), ("clamp_inner", 1 if clamp == "inner" else 0),
                     ("volume_m3", volume), ("external_work_j", work_j), ("load_virial_j", virial)):
            f.write(f"#: {k} {v:.9g}\n")
        for L in sorted(free_load):
            for t, axis in enumerate("xyz"):
                f.write(f"#: free_load_{L}_{axis}_n {free_load[L][t]:.9g}\n")
            for t, axis in enumerate("xyz"):
                f.write(f"#: free_moment_{L}_{axis}_nm {free_moment[L][t]:.9g}\n")
        for i in free[::stride]:
            e = els[i]
            uc = [sum(u[e[k]][t] for k in range(8, 20)) / 4 - sum(u[e[k]][t] for k in range(8)) / 4 for t in range(3)]
            umax = max(umax, math.sqrt(sum(t * t for t in uc)))
            f.write("%.6f %.6f %.6f %.9e %.9e %.9e\n" % (*xyz[i], *(1e3 * t for t in uc)))
    print(f"{ref}: {len(free[::stride])} samples, max |u| {1e3 * umax:.6f} mm, external work {work_j:.6e} J, "
          f"virial {virial:.6e} J against T V {T * volume:.6e} J")


if __name__ == "__main__":
    main()
