# The finite-element references of lungmps's bending cases (issue 19): a structured mesh of
# quadratic hexahedra (C3D20R) of a box, and CalculiX's *FREQUENCY for its first modes.
#   python3 docs/calculix/free_bar.py bar 80 8    -> bar_80_8.inp  (MphElastic's free-free bar, 0.5 x 0.05 x 0.05 m,
#                                                   E 1e5 Pa, nu 0.3, rho 1000)
#   python3 docs/calculix/free_bar.py cantilever 80 8 -> cantilever_80_8.inp (spec 7b's beam, 0.2 x 0.02 x 0.02 m, E 2e6 Pa,
#                                                   nu 0.3975, rho 1000, the face x = 0 held)
#   ccx bar_80_8     (Debian calculix-ccx; the eigenvalues in bar_80_8.dat: the first bending mode is
#                     the first pair above the six rigid modes; T = 2 pi / omega)
# Results (tests/validation/reference/): bar omega 12.48375 rad/s, T 0.50331 s (40 x 4 x 4: 12.48383);
# cantilever omega 22.70413 rad/s, T 0.27674 s (40 x 4 x 4: 22.72365).
import sys
case, nx, ny = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
nz = ny
if case == "bar":
    L, H, E, nu, rho = 0.5, 0.05, 1e5, 0.3, 1000.0
elif case == "cantilever":
    L, H, E, nu, rho = 0.2, 0.02, 2e6, 0.3975, 1000.0
else:
    sys.exit("free_bar.py: case 'bar' or 'cantilever'")
# nodes on a (2nx+1)(2ny+1)(2nz+1) grid, keep those a 20-node hex uses (no face/body centres)
def nid(i, j, k): return 1 + i + (2*nx+1)*(j + (2*ny+1)*k)
used = set()
els = []
for ek in range(nz):
    for ej in range(ny):
        for ei in range(nx):
            i0, j0, k0 = 2*ei, 2*ej, 2*ek
            c = lambda a, b, d: nid(i0+a, j0+b, k0+d)
            # C3D20 node order: corners 1-4 bottom (z0), 5-8 top, then mid-edges 9-12 bottom, 13-16 top, 17-20 vertical
            n = [c(0,0,0), c(2,0,0), c(2,2,0), c(0,2,0), c(0,0,2), c(2,0,2), c(2,2,2), c(0,2,2),
                 c(1,0,0), c(2,1,0), c(1,2,0), c(0,1,0), c(1,0,2), c(2,1,2), c(1,2,2), c(0,1,2),
                 c(0,0,1), c(2,0,1), c(2,2,1), c(0,2,1)]
            used.update(n); els.append(n)
out = ["*NODE"]
for k in range(2*nz+1):
    for j in range(2*ny+1):
        for i in range(2*nx+1):
            if nid(i,j,k) in used:
                out.append(f"{nid(i,j,k)}, {L*i/(2*nx):.9g}, {H*j/(2*ny):.9g}, {H*k/(2*nz):.9g}")
out.append("*ELEMENT, TYPE=C3D20R, ELSET=BAR")
for e, n in enumerate(els, 1):
    out.append(f"{e}, " + ", ".join(str(v) for v in n[:15]) + ",")
    out.append(", ".join(str(v) for v in n[15:]))
out += ["*MATERIAL, NAME=M", "*ELASTIC", f"{E}, {nu}", "*DENSITY", f"{rho}", "*SOLID SECTION, ELSET=BAR, MATERIAL=M"]
if case == "cantilever":
    out += ["*NSET, NSET=ROOT"] + [str(nid(0, j, k)) for k in range(2 * nz + 1) for j in range(2 * ny + 1) if nid(0, j, k) in used]
    out += ["*BOUNDARY", "ROOT, 1, 3"]
out += ["*STEP", "*FREQUENCY", "12" if case == "bar" else "4", "*END STEP"]
open(f"{case}_{nx}_{ny}.inp", "w").write("\n".join(out) + "\n")
