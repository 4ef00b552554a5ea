"""Argument parsing shared by the ``safl`` commands: the parser with one-line errors, the typed
number and integer arguments."""

from __future__ import annotations

import argparse
import math

from safl.exit_codes import EXIT_BAD_INPUT
from safl.systems.checks import MAX_SEED


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``safl simulate: error: ... (see safl simulate --help)``)."""

    def error(self, message):
        """Exits with code 2 and one line: the message, and where the help is."""
        message = " ".join(message.split())
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def number(field: str, lo: float = 0.0, lo_open: bool = True):
    """An argparse ``type``: a finite number ``> lo`` (``>= lo`` unless ``lo_open``)."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (math.isfinite(v) and (v > lo if lo_open else v >= lo)):
            raise argparse.ArgumentTypeError(
                f"expected a finite number {'>' if lo_open else '>='} {lo:g}, got {text!r}"
            )
        return v

    return parse


def integer(field: str, lo: int, hi: int = MAX_SEED):
    """An argparse ``type``: an integer in ``[lo, hi]``."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer in [{lo}, {hi}], got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"expected an integer in [{lo}, {hi}], got {text!r}")
        return v

    return parse


def one_line(err) -> str:
    """``err``'s message on one line."""
    return " ".join(str(err).split())


def add_scenario_args(p: argparse.ArgumentParser, names, default: str = "known-jacobian") -> None:
    """``--scenario NAME`` (one of ``names``) and ``--config FILE.yaml`` (its keys replace the
    scenario's), the pair of every command that takes a scenario."""
    p.add_argument(
        "--scenario",
        default=default,
        choices=names,
        metavar="NAME",
        help=f"frozen scenario to run: {', '.join(names)} (default: %(default)s)",
    )
    p.add_argument(
        "--config",
        metavar="FILE.yaml",
        help="YAML file whose keys replace the scenario's (e.g. 'duration_s: 5' or "
        "'gains: {K_r: [40, 10]}'); unknown keys are an error",
    )


def add_controller_arg(p: argparse.ArgumentParser, controllers) -> None:
    """``--controller NAME``: replace the scenario's compensator by one of ``controllers``."""
    p.add_argument(
        "--controller",
        choices=controllers,
        metavar="NAME",
        help=f"replace the scenario's compensator: {', '.join(controllers)}",
    )
