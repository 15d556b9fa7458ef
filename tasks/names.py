"""The one name table: paper task names, registry ids, short names, descriptions and plans.

Every CLI resolves `env=...` through :func:`resolve`, so `NutAssembly`, `RS-NutAssembly` and
`NutAssembly-v1` all name the same task. Descriptions and reference plans are the paper's
Appendix F verbatim (the GPT-4 plans), kept here for every benchmark task, built or not, so the
planner can be evaluated on the whole benchmark.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

CONDITIONS = ("grasp", "place", "push", "open", "close", "turn")


@dataclass(frozen=True)
class TaskSpec:
    paper_name: str
    env_id: str
    suite: str
    description: str
    plan: tuple[tuple[str, str], ...]
    labels: tuple[str, ...]
    """Text labels of the scene: what a plan may name (its regions plus other scene objects)."""
    aliases: tuple[str, ...] = ()

    @property
    def short_name(self) -> str:
        return self.env_id.removesuffix("-v1")


def _pp(paper: str, short: str, desc: str, plan, labels) -> TaskSpec:
    bins = ("bin 1", "bin 2", "bin 3", "bin 4")
    alias = short.removeprefix("PickPlace")
    return TaskSpec(paper, f"{short}-v1", "robosuite", desc, plan, tuple(labels) + bins,
                    aliases=(alias, f"RS-{alias}"))


TASKS: tuple[TaskSpec, ...] = (
    # Robosuite
    TaskSpec("RS-Lift", "Lift-v1", "robosuite", "lift the red cube.",
             (("red cube", "grasp"),), ("red cube",)),
    TaskSpec("RS-Door", "Door-v1", "robosuite", "open the door.",
             (("door handle", "grasp"),), ("door handle", "door")),
    TaskSpec("RS-NutAssembly", "NutAssembly-v1", "robosuite",
             "The silver nut goes on the silver peg and the gold nut goes on the gold peg.",
             (("silver nut", "grasp"), ("silver peg", "place"),
              ("gold nut", "grasp"), ("gold peg", "place")),
             ("silver nut", "silver peg", "gold nut", "gold peg")),
    TaskSpec("RS-NutAssemblySquare", "NutAssemblySquare-v1", "robosuite",
             "The gold nut goes on the gold peg.",
             (("gold nut", "grasp"), ("gold peg", "place")),
             ("gold nut", "gold peg", "silver peg"), aliases=("RS-NutSquare", "NutSquare")),
    TaskSpec("RS-NutAssemblyRound", "NutAssemblyRound-v1", "robosuite",
             "The silver nut goes on the silver peg.",
             (("silver nut", "grasp"), ("silver peg", "place")),
             ("silver nut", "silver peg", "gold peg"), aliases=("RS-NutRound", "NutRound")),
    _pp("RS-PickPlaceCan", "PickPlaceCan", "can goes into bin 1.",
        (("can", "grasp"), ("bin 1", "place")), ("can",)),
    _pp("RS-PickPlaceMilk", "PickPlaceMilk", "milk goes into bin 2.",
        (("milk", "grasp"), ("bin 2", "place")), ("milk",)),
    _pp("RS-PickPlaceCereal", "PickPlaceCereal", "cereal goes into bin 3.",
        (("cereal", "grasp"), ("bin 3", "place")), ("cereal",)),
    _pp("RS-PickPlaceBread", "PickPlaceBread", "bread slice goes into bin 4.",
        (("bread slice", "grasp"), ("bin 4", "place")), ("bread slice",)),
    _pp("RS-PickPlaceCanBread", "PickPlaceCanBread", "can goes into bin 1, bread slice in bin 4.",
        (("can", "grasp"), ("bin 1", "place"), ("bread slice", "grasp"), ("bin 4", "place")),
        ("can", "bread slice")),
    _pp("RS-PickPlaceCerealMilk", "PickPlaceCerealMilk",
        "milk goes into in bin 2, cereal in bin 3.",
        (("cereal", "grasp"), ("bin 3", "place"), ("milk", "grasp"), ("bin 2", "place")),
        ("cereal", "milk")),
    # Meta-World
    TaskSpec("MW-Assembly", "MWAssembly-v1", "metaworld", "put the green wrench on the maroon peg.",
             (("green wrench", "grasp"), ("maroon peg", "place")), ("green wrench", "maroon peg")),
    TaskSpec("MW-Disassemble", "MWDisassemble-v1", "metaworld",
             "remove the green wrench from the peg.",
             (("green wrench", "grasp"),), ("green wrench", "peg")),
    TaskSpec("MW-Hammer", "MWHammer-v1", "metaworld", "use the red hammer to push in the nail.",
             (("red hammer", "grasp"), ("nail", "push")), ("red hammer", "nail")),
    TaskSpec("MW-Bin-Picking", "MWBinPicking-v1", "metaworld",
             "move the cube in the red bin into the blue bin.",
             (("cube in red bin", "grasp"), ("blue bin", "place")),
             ("cube in red bin", "red bin", "blue bin")),
    # Kitchen
    TaskSpec("K-Microwave", "KitchenMicrowave-v1", "kitchen", "pull the microwave door open.",
             (("microwave door handle", "open"),), ("microwave door handle", "microwave"),
             aliases=("Kitchen-Microwave",)),
    TaskSpec("K-Slide", "KitchenSlide-v1", "kitchen",
             "use the rightmost vertical bar to slide the door.",
             (("rightmost vertical bar", "open"),), ("rightmost vertical bar", "slide cabinet"),
             aliases=("Kitchen-Slide",)),
    TaskSpec("K-Light", "KitchenLight-v1", "kitchen",
             "use the round knob to flick the light switch.",
             (("knob", "turn"),), ("knob", "light switch"), aliases=("Kitchen-Light",)),
    TaskSpec("K-Burner", "KitchenBurner-v1", "kitchen",
             "rotate the top left burner with the red tip.",
             (("top left burner with the red tip", "turn"),),
             ("top left burner with the red tip",), aliases=("Kitchen-Burner",)),
    TaskSpec("K-Kettle", "KitchenKettle-v1", "kitchen", "move the kettle forward.",
             (("kettle", "push"),), ("kettle",), aliases=("Kitchen-Kettle",)),
    # Obstructed Suite
    TaskSpec("OS-Lift", "ObstructedLift-v1", "obstructed", "lift red can from wooden bin.",
             (("red can", "grasp"),), ("red can", "wooden bin")),
    TaskSpec("OS-Assembly", "ObstructedAssembly-v1", "obstructed",
             "move the table leg, which is already in your hand, into the empty hole.",
             (("empty hole", "place"),), ("empty hole", "table leg", "table top")),
    TaskSpec("OS-Push", "ObstructedPush-v1", "obstructed",
             "push the red block onto the green circle.",
             (("red block", "grasp"),), ("red block", "green circle")),
)


def _key(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower().removesuffix("-v1"))


_BY_KEY: dict[str, TaskSpec] = {}
for _spec in TASKS:
    for _name in (_spec.paper_name, _spec.env_id, _spec.short_name, *_spec.aliases):
        _BY_KEY.setdefault(_key(_name), _spec)


def spec(name: str) -> TaskSpec:
    """The catalog entry for any of a task's names (built or not)."""
    try:
        return _BY_KEY[_key(name)]
    except KeyError:
        raise KeyError(f"unknown task {name!r}; benchmark tasks: "
                       f"{', '.join(s.paper_name for s in TASKS)}") from None


def registered_ids() -> list[str]:
    """Ids of catalog tasks that are built and in ManiSkill's registry."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    return [s.env_id for s in TASKS if s.env_id in REGISTERED_ENVS]


def resolve(name: str) -> str:
    """Registry id for `env=...`; raises a ValueError listing the PSL tasks that exist."""
    available = registered_ids()
    entry = _BY_KEY.get(_key(name))
    if entry is not None and entry.env_id in available:
        return entry.env_id
    what = "not built yet" if entry is not None else "unknown"
    raise ValueError(f"{what} env {name!r}; PSL tasks: "
                     + ", ".join(f"{i.removesuffix('-v1')} ({spec(i).paper_name})"
                                 for i in available))
