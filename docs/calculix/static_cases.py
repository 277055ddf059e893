# The finite-element references of lungmps's static cross-checks: three linear static
# problems on shapes made here, solved by CalculiX with quadratic elements, their displacement
# written at a few hundred sample nodes (mm, the patient frame's axes) for the validation test
# SolverValidation.StaticAgainstCalculix and `lungmps-study --case static_fe`.
#
#   python3 docs/calculix/static_cases.py CASE [OUT_DIR]
#       writes OUT_DIR/CASE.inp, runs `ccx CASE` there (Debian calculix-ccx; gmsh for the sphere's
#       mesh) and writes OUT_DIR/static_CASE_calculix.txt; committed in tests/validation/reference/.
#
# CASE (all lengths in the solver's SI units inside the .inp; the sample file in mm):
#   block       a block 50 x 50 x 25 mm (x, y, z) of lung tissue (E 780 Pa, nu 0.46), the face
#               z = 0 clamped, the face z = 25 mm under a uniform shear traction of 0.5 Pa along +x:
#               shear and bending of a squat body, whose answer has a rotation a wrong stiffness shows.
#               C3D20R, 20 x 20 x 10 elements; samples on a 10 x 10 x 5 mm grid (216 nodes).
#   sphere      a sphere of radius 25 mm of lung tissue, its cap above z = 12.5 mm held (the cap is
#               rigid, so the mesh is the sphere below the plane with that face held), a uniform
#               outward traction of 1 Pa on the rest of its surface: a lung-like body inflated with
#               its apex fixed. C3D10 from gmsh (-order 2, 1.5 mm), pressure on the element faces;
#               samples the nodes nearest a 5 mm grid (offset 2.5 mm) inside.
#   cantilever  spec 7b's beam (0.2 x 0.02 x 0.02 m, E 2e6 Pa, nu 0.3975, rho 1000), the face
#               x = 0 clamped, under gravity of 0.1 m/s^2 along -y (tip deflection about 0.3 mm).
#               C3D20R, 80 x 8 x 8 elements; samples every 10 mm along x at y, z in {0, 10, 20} mm.
import math
import os
import subprocess
import sys

from fe_box import box_c3d20r, inp_lines

LUNG = (780.0, 0.46, 960.0)


def material(E, nu, rho, elset):
    return ["*MATERIAL, NAME=M", "*ELASTIC", f"{E}, {nu}", "*DENSITY", f"{rho}", f"*SOLID SECTION, ELSET={elset}, MATERIAL=M"]


def nset(name, ids):
    out = [f"*NSET, NSET={name}"]
    ids = sorted(ids)
    for a in range(0, len(ids), 12):
        out.append(", ".join(str(i) for i in ids[a:a + 12]))
    return out


def static_step(loads):
    return ["*STEP", "*STATIC"] + loads + ["*NODE PRINT, NSET=SAMPLE", "U", "*END STEP"]


def block():
    lx, ly, lz, nx, ny, nz = 0.05, 0.05, 0.025, 20, 20, 10
    nodes, els, nid = box_c3d20r(lx, ly, lz, nx, ny, nz)
    out = inp_lines(nodes, els, "C3D20R", "B") + material(*LUNG, "B")
    base = [nid(i, j, 0) for j in range(2 * ny + 1) for i in range(2 * nx + 1) if nid(i, j, 0) in nodes]
    out += nset("BASE", base) + ["*BOUNDARY", "BASE, 1, 3"]
    # The shear traction on the top face (an element's nodes 5-8 and 13-16): *DLOAD gives only
    # a pressure, so the consistent nodal forces of a uniform traction on an 8-node serendipity
    # face: each corner -1/12, each mid-edge node 1/3 of the face's area times the traction.
    tau, area = 0.5, (lx / nx) * (ly / ny)
    f = {}
    for e in els:
        if max(nodes[n][2] for n in e[4:8]) < lz - 1e-12:
            continue
        for n in e[4:8]:
            f[n] = f.get(n, 0.0) - tau * area / 12
        for n in e[12:16]:
            f[n] = f.get(n, 0.0) + tau * area / 3
    loads = ["*CLOAD"] + [f"{n}, 1, {v:.12g}" for n, v in sorted(f.items())]
    sample = [nid(i, j, k) for k in range(0, 2 * nz + 1, 4) for j in range(0, 2 * ny + 1, 8) for i in range(0, 2 * nx + 1, 8)]
    sample += [nid(i, j, 2 * nz) for j in range(0, 2 * ny + 1, 8) for i in range(0, 2 * nx + 1, 8)]  # the loaded face
    return out + nset("SAMPLE", set(sample)) + static_step(loads), nodes


def cantilever():
    L, H, nx, ny = 0.2, 0.02, 80, 8
    E, nu, rho = 2e6, 0.3975, 1000.0
    nodes, els, nid = box_c3d20r(L, H, H, nx, ny, ny)
    out = inp_lines(nodes, els, "C3D20R", "B") + material(E, nu, rho, "B")
    root = [nid(0, j, k) for k in range(2 * ny + 1) for j in range(2 * ny + 1) if nid(0, j, k) in nodes]
    out += nset("ROOT", root) + ["*BOUNDARY", "ROOT, 1, 3"]
    loads = ["*DLOAD", "B, GRAV, 0.1, 0., -1., 0."]
    sample = [nid(i, j, k) for k in (0, ny, 2 * ny) for j in (0, ny, 2 * ny) for i in range(0, 2 * nx + 1, 8)]
    return out + nset("SAMPLE", sample) + static_step(loads), nodes


def read_gmsh_inp(path):
    """Nodes and C3D10 elements of a gmsh .inp export (other element types skipped)."""
    nodes, els, mode, etype = {}, [], None, None
    pending = []
    for line in open(path):
        s = line.strip()
        if not s or s.startswith("**"):
            continue
        if s.startswith("*"):
            mode = s.split(",")[0].upper()
            etype = None
            if mode == "*ELEMENT":
                etype = [p.split("=")[1].strip().upper() for p in s.split(",") if p.strip().upper().startswith("TYPE")][0]
            continue
        vals = [v for v in s.split(",") if v.strip()]
        if mode == "*NODE":
            nodes[int(vals[0])] = tuple(float(v) for v in vals[1:4])
        elif mode == "*ELEMENT" and etype == "C3D10":
            pending += [int(v) for v in vals]
            if len(pending) >= 11:
                els.append(pending[1:11])
                pending = []
    return nodes, els


def sphere(work):
    R, zc, h = 0.025, 0.0125, 0.0015
    geo = os.path.join(work, "sphere.geo")
    open(geo, "w").write(
        'SetFactory("OpenCASCADE");\n'
        f"Sphere(1) = {{0, 0, 0, {R}}};\n"
        f"Box(2) = {{-{2 * R}, -{2 * R}, {zc}, {4 * R}, {4 * R}, {2 * R}}};\n"
        "BooleanDifference{ Volume{1}; Delete; }{ Volume{2}; Delete; }\n"
        f"Mesh.CharacteristicLengthMax = {h};\nMesh.ElementOrder = 2;\n")
    msh = os.path.join(work, "sphere_mesh.inp")
    subprocess.run(["gmsh", "-3", "-format", "inp", geo, "-o", msh], check=True, stdout=subprocess.DEVNULL)
    nodes, raw = read_gmsh_inp(msh)
    # Mid-edge nodes in CalculiX order (5: 1-2, 6: 2-3, 7: 3-1, 8: 1-4, 9: 2-4, 10: 3-4), found by
    # position, whatever order the exporter used.
    edges = ((0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3))
    els = []
    for e in raw:
        c, mids = e[:4], e[4:]
        out = list(c)
        for a, b in edges:
            m = [(nodes[c[a]][t] + nodes[c[b]][t]) / 2 for t in range(3)]
            out.append(min(mids, key=lambda n: sum((nodes[n][t] - m[t]) ** 2 for t in range(3))))
        els.append(out)
    out = inp_lines(nodes, els, "C3D10", "S") + material(*LUNG, "S")
    top = [n for n, p in nodes.items() if p[2] > zc - 1e-9]
    out += nset("TOP", top) + ["*BOUNDARY", "TOP, 1, 3"]
    # Outward traction 1 Pa = pressure -1 Pa on every boundary face off the held plane.
    # C3D10 faces (corner nodes): 1: 1-2-3, 2: 1-4-2, 3: 2-4-3, 4: 3-4-1.
    faces = ((0, 1, 2), (0, 3, 1), (1, 3, 2), (2, 3, 0))
    count = {}
    for e, n in enumerate(els, 1):
        for f, idx in enumerate(faces, 1):
            key = tuple(sorted(n[i] for i in idx))
            count.setdefault(key, []).append((e, f))
    loads = ["*DLOAD"]
    for key, owners in count.items():
        if len(owners) == 1 and not all(nodes[v][2] > zc - 1e-9 for v in key):
            loads.append(f"{owners[0][0]}, P{owners[0][1]}, -1.0")
    corner = {v for e in els for v in e[:4]}
    sample = set()
    g = 0.005
    k = int(R / g) + 1
    for a in range(-k, k):
        for b in range(-k, k):
            for c in range(-k, k):
                p = ((a + 0.5) * g, (b + 0.5) * g, (c + 0.5) * g)
                if math.sqrt(sum(t * t for t in p)) > R - 0.5 * g or p[2] > zc:
                    continue
                sample.add(min(corner, key=lambda n: sum((nodes[n][t] - p[t]) ** 2 for t in range(3))))
    return out + nset("SAMPLE", sample) + static_step(loads), nodes


def read_displacements(dat):
    u, on = {}, False
    for line in open(dat):
        if line.strip().startswith("displacements"):
            on = True
            continue
        vals = line.split()
        if on and len(vals) == 4:
            u[int(vals[0])] = tuple(float(v) for v in vals[1:])
    return u


def main():
    case = sys.argv[1] if len(sys.argv) > 1 else ""
    work = sys.argv[2] if len(sys.argv) > 2 else "."
    if case not in ("block", "sphere", "cantilever"):
        sys.exit("static_cases.py: CASE is block, sphere or cantilever")
    os.makedirs(work, exist_ok=True)
    lines, nodes = {"block": block, "cantilever": cantilever}[case]() if case != "sphere" else sphere(work)
    open(os.path.join(work, case + ".inp"), "w").write("\n".join(lines) + "\n")
    subprocess.run(["ccx", case], cwd=work, check=True, stdout=subprocess.DEVNULL)
    u = read_displacements(os.path.join(work, case + ".dat"))
    if not u:
        sys.exit(f"static_cases.py: {work}/{case}.dat has no displacements")
    ref = os.path.join(work, f"static_{case}_calculix.txt")
    with open(ref, "w") as f:
        f.write(f"# CalculiX 2.20 linear static, docs/calculix/static_cases.py {case}: {len(nodes)} nodes; "
                f"{len(u)} sample nodes: x y z ux uy uz (mm)\n")
        for n in sorted(u):
            p = [1e3 * t for t in nodes[n]]
            f.write("%.6f %.6f %.6f %.9e %.9e %.9e\n" % (*p, *(1e3 * t for t in u[n])))
    umax = max(math.sqrt(sum(t * t for t in v)) for v in u.values())
    print(f"{ref}: {len(u)} samples, max |u| {1e3 * umax:.6f} mm")


if __name__ == "__main__":
    main()
