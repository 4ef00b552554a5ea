"""The names of the controllers a scenario can choose (``controller:``; ``safl simulate
--controller``), without importing them: the command line's choices read this before anything
heavy is loaded. :data:`safl.systems.control.factory.CONTROLLERS` builds each, in this order
(``tests/test_layout.py`` checks that the two agree)."""

#: every controller name, in the factory's order
CONTROLLER_NAMES = (
    "afl",
    "pd",
    "afl-fixed",
    "afl-fixed-fair",
    "nn",
    "computed-torque",
    "osc",
    "osc-matched",
    "impedance",
    "impedance-matched",
    "slotine-li",
    "diffik-idc",
)

#: the field's peers (systems/control/peers.py, docs/peers.md): float-only systems with the AFL's
#: ports on the controller's nominal model; not scalar-convertible, no ``set_gain``, no compiled plan
PEER_CONTROLLER_NAMES = ("osc", "osc-matched", "impedance", "impedance-matched", "slotine-li", "diffik-idc")
