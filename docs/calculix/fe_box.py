# A structured mesh of quadratic hexahedra (CalculiX C3D20R) of the box [0, lx] x [0, ly] x [0, lz]
# with nx x ny x nz elements, shared by free_bar.py and static_cases.py.
#   nodes, elements, nid = box_c3d20r(lx, ly, lz, nx, ny, nz)
# nodes: {id: (x, y, z)} (only those a 20-node hex uses: no face or body centres); elements: lists of
# 20 node ids in C3D20 order; nid(i, j, k): the id of grid point (i, j, k) of the (2nx+1)(2ny+1)(2nz+1)
# grid of half-element steps.


def box_c3d20r(lx, ly, lz, nx, ny, nz):
    def nid(i, j, k):
        return 1 + i + (2 * nx + 1) * (j + (2 * ny + 1) * k)

    used, els = set(), []
    for ek in range(nz):
        for ej in range(ny):
            for ei in range(nx):
                i0, j0, k0 = 2 * ei, 2 * ej, 2 * ek
                c = lambda a, b, d: nid(i0 + a, j0 + b, k0 + d)
                # C3D20 node order: corners 1-4 bottom (z0), 5-8 top, then mid-edges 9-12 bottom, 13-16 top, 17-20 vertical
                n = [c(0, 0, 0), c(2, 0, 0), c(2, 2, 0), c(0, 2, 0), c(0, 0, 2), c(2, 0, 2), c(2, 2, 2), c(0, 2, 2),
                     c(1, 0, 0), c(2, 1, 0), c(1, 2, 0), c(0, 1, 0), c(1, 0, 2), c(2, 1, 2), c(1, 2, 2), c(0, 1, 2),
                     c(0, 0, 1), c(2, 0, 1), c(2, 2, 1), c(0, 2, 1)]
                used.update(n)
                els.append(n)
    nodes = {}
    for k in range(2 * nz + 1):
        for j in range(2 * ny + 1):
            for i in range(2 * nx + 1):
                if nid(i, j, k) in used:
                    nodes[nid(i, j, k)] = (lx * i / (2 * nx), ly * j / (2 * ny), lz * k / (2 * nz))
    return nodes, els, nid


def inp_lines(nodes, els, etype, elset):
    """*NODE and *ELEMENT cards (ids in order; an element's nodes over lines of at most 15)."""
    out = ["*NODE"] + [f"{i}, {x:.9g}, {y:.9g}, {z:.9g}" for i, (x, y, z) in sorted(nodes.items())]
    out.append(f"*ELEMENT, TYPE={etype}, ELSET={elset}")
    for e, n in enumerate(els, 1):
        if len(n) > 15:
            out.append(f"{e}, " + ", ".join(str(v) for v in n[:15]) + ",")
            out.append(", ".join(str(v) for v in n[15:]))
        else:
            out.append(f"{e}, " + ", ".join(str(v) for v in n))
    return out
