"""The options a car-following run adds to ``frarl evaluate`` and ``frarl falsify``.

Plain data (:class:`frarl.world_options.WorldOption`), importable without the simulator or
SB3, since the command line is parsed before any run is read; ``CarFollowingWorld`` applies
them (:mod:`frarl.car_following.training.world`).

- ``--standstill reverse|hold``: the policy in the other standstill world (issue 12);
- ``--shield``: the policy behind the safety shield (a labelled baseline);
- ``frarl falsify --space train|rich``: the config's search space or issue 12's richer one.
"""

from __future__ import annotations

from frarl.registration import STANDSTILL_MODES
from frarl.world_options import WorldOption

#: ``frarl falsify --space`` names, and ``falsification.spaces``' (defined here, where building
#: the parser imports no training module; frarl.car_following.training.config reads them).
SPACES = ("train", "rich")

OWNER = "car-following runs (system: ba|acc)"

_STANDSTILL = {
    "choices": STANDSTILL_MODES,
    "help": "braking at v_ego = 0: reverse or hold (default: the run's env.standstill)",
}

OPTIONS: tuple[WorldOption, ...] = (
    WorldOption("evaluate", "--standstill", OWNER, _STANDSTILL),
    WorldOption(
        "evaluate",
        "--shield",
        OWNER,
        {
            "action": "store_true",
            "help": "the policy behind the safety shield (a baseline: "
            "evaluation/<set>_shield.json)",
        },
    ),
    WorldOption(
        "falsify",
        "--space",
        OWNER,
        {
            "choices": SPACES,
            "default": "train",
            "help": "search space: the config's (train) or issue 12's richer one (rich)",
        },
    ),
    WorldOption("falsify", "--standstill", OWNER, _STANDSTILL),
    WorldOption(
        "falsify",
        "--shield",
        OWNER,
        {
            "action": "store_true",
            "help": "the policy behind the safety shield (a baseline: RUN/falsification_shield)",
        },
    ),
)
