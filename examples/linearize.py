"""Linearizing the closed loop at a point of the paper trajectory with Drake's AutoDiff.

The plant + controller of the ``known-jacobian`` scenario (the desired trajectory as the
diagram's input) is converted with ``diagram.ToAutoDiffXd()``; Drake's
``FirstOrderTaylorApproximation`` at the state the closed loop reaches at time ``t`` gives
``A = df/dx``, checked against central finite differences of the ``float`` diagram
(:func:`safl.analysis.studies.linearization.linearize_closed_loop`). The eigenvalues are printed
beside the gains that set them: the fast joint-space PD modes (``K_r`` and the inertia with
the rotor), the task-space modes (``alpha``) and the slow adaptation modes (the leakages).

Run: ``python examples/linearize.py [--time 5]``.
"""

from __future__ import annotations

import argparse

from safl.analysis.studies.linearization import linearize_closed_loop, mode_table
from safl.models.scenarios.io import load_scenario


def linearize(t: float = 5.0) -> dict:
    """Linearizes the paper scenario's closed loop at time ``t`` [s, > 0]. Returns ``A``
    (AutoDiff), ``A_fd`` (central differences), their max relative difference, the
    eigenvalues and the table of predicted modes."""
    lin = linearize_closed_loop(load_scenario("known-jacobian"), t)
    return {
        "A": lin.A,
        "A_fd": lin.A_fd,
        "max_rel_diff": lin.max_rel_diff,
        "eigenvalues": lin.eigenvalues,
        "table": mode_table(lin),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time", type=float, default=5.0, help="time on the trajectory [s] (default 5)")
    out = linearize(parser.parse_args(argv).time)
    print(f"A: {out['A'].shape}, AutoDiff vs central differences: max rel diff {out['max_rel_diff']:.2e}")
    print(out["table"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
