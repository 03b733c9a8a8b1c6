"""OMPL's Reeds-Shepp and Dubins distances for pose pairs, the reference of merlin's curves
(components/planner/tests/planner.rs). Reads lines `rho x0 y0 t0 x1 y1 t1` from stdin and prints
`reeds_shepp dubins` per line, from OMPL's ReedsSheppStateSpace and DubinsStateSpace (pip ompl)."""
import sys

from ompl import base as ob


def main():
    spaces = {}
    out = []
    for line in sys.stdin:
        rho, x0, y0, t0, x1, y1, t1 = map(float, line.split())
        if rho not in spaces:
            spaces[rho] = []
            for space in (ob.ReedsSheppStateSpace(rho), ob.DubinsStateSpace(rho)):
                bounds = ob.RealVectorBounds(2)
                bounds.setLow(-1e6)
                bounds.setHigh(1e6)
                space.setBounds(bounds)
                space.setup()  # the wheel's states are unusable before setup()
                spaces[rho].append((space, space.allocState(), space.allocState()))
        row = []
        for space, a, b in spaces[rho]:
            a.setX(x0)
            a.setY(y0)
            a.setYaw(t0)
            b.setX(x1)
            b.setY(y1)
            b.setYaw(t1)
            row.append(repr(space.distance(a, b)))
        out.append(" ".join(row))
    print("\n".join(out))


main()
