# The finite-element references of lungmps's bending cases: a structured mesh of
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

from fe_box import box_c3d20r, inp_lines
case, nx, ny = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
nz = ny
if case == "bar":
    L, H, E, nu, rho = 0.5, 0.05, 1e5, 0.3, 1000.0
elif case == "cantilever":
    L, H, E, nu, rho = 0.2, 0.02, 2e6, 0.3975, 1000.0
else:
    sys.exit("free_bar.py: case 'bar' or 'cantilever'")
nodes, els, nid = box_c3d20r(L, H, H, nx, ny, nz)
out = inp_lines(nodes, els, "C3D20R", "BAR")
out += ["*MATERIAL, NAME=M", "*ELASTIC", f"{E}, {nu}", "*DENSITY", f"{rho}", "*SOLID SECTION, ELSET=BAR, MATERIAL=M"]
if case == "cantilever":
    out += ["*NSET, NSET=ROOT"] + [str(nid(0, j, k)) for k in range(2 * nz + 1) for j in range(2 * ny + 1) if nid(0, j, k) in nodes]
    out += ["*BOUNDARY", "ROOT, 1, 3"]
out += ["*STEP", "*FREQUENCY", "12" if case == "bar" else "4", "*END STEP"]
open(f"{case}_{nx}_{ny}.inp", "w").write("\n".join(out) + "\n")
