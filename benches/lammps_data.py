"""The last frame of a granrheo `--trajectory` dump as a LAMMPS data file.

    python3 benches/lammps_data.py TRAJECTORY.dump OUT.data

2D, `atom_style sphere` (id type diameter density x y z): grains are type
1, wall disks type 2 (kept still by the LAMMPS input, as walls). The box is
periodic in x over granrheo's L_x; in y it spans the wall disks with a
margin, for a fixed (`f`) boundary. Velocities are written in a
Velocities section (v, ω), so both codes start from the same state.
"""
import sys


def last_frame(path):
    lines = open(path).read().split("\n")
    starts = [k for k, l in enumerate(lines) if l == "ITEM: TIMESTEP"]
    k = starts[-1]
    n = int(lines[k + 3])
    xlo, xhi = map(float, lines[k + 5].split())
    cols = lines[k + 8].split()[2:]
    rows = [dict(zip(cols, map(float, l.split()))) for l in lines[k + 9 : k + 9 + n]]
    return xlo, xhi, rows


def main():
    src, out = sys.argv[1], sys.argv[2]
    xlo, xhi, rows = last_frame(src)
    ys = [r["y"] for r in rows]
    rmax = max(r["radius"] for r in rows)
    ylo, yhi = min(ys) - 2 * rmax, max(ys) + 2 * rmax
    with open(out, "w") as f:
        f.write(f"granrheo packing from {src}\n\n{len(rows)} atoms\n2 atom types\n\n")
        f.write(f"{xlo!r} {xhi!r} xlo xhi\n{ylo!r} {yhi!r} ylo yhi\n-0.5 0.5 zlo zhi\n\nAtoms # sphere\n\n")
        for r in rows:
            kind = 2 if int(r["type"]) == 2 else 1
            f.write(f"{int(r['id'])} {kind} {2 * r['radius']!r} 1.0 {r['x']!r} {r['y']!r} 0.0\n")
        f.write("\nVelocities\n\n")
        for r in rows:
            moving = int(r["type"]) == 1
            vx, vy, w = (r["vx"], r["vy"], r["omegaz"]) if moving else (0.0, 0.0, 0.0)
            f.write(f"{int(r['id'])} {vx!r} {vy!r} 0.0 0.0 0.0 {w!r}\n")


if __name__ == "__main__":
    main()
