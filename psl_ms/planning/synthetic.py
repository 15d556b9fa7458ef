"""Synthetic planning tasks, (description, scene labels, plan), to fine-tune the local planner.

A 135M model shown three worked examples copies their form rather than reading the task (see
BENCHMARKS.md). Fine-tuned on a few thousand generated tasks it learns the plan conventions of
the paper's Appendix F instead: a pick is a grasp; a move is a grasp of the object then a place
at its destination, in the order the description gives; an object already in the hand is only
placed; pushes, turns, opens and closes act on the part the hand touches (a handle where the
scene has one); a tool is grasped before it pushes, but a fixture's own part ("the lower
lever") is where the hand opens or closes it. Everyday objects only: no benchmark label,
object noun or description appears (`tests/test_planning_synthetic.py` checks), so the
benchmark and the independent held-out set (`scripts/planner_cases.py`) stay unseen.
"""

from __future__ import annotations

import random
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from .base import Step

Plan = tuple[tuple[str, str], ...]

THINGS = (
    "apple", "sponge", "mug", "spoon", "marker", "battery", "tennis ball", "toy car", "bottle",
    "cup", "pear", "lemon", "screwdriver", "towel", "book", "phone", "remote", "glue stick",
    "eraser", "dice", "key", "tape roll", "cork", "teddy bear", "carrot", "egg", "brush",
    "candle", "stapler", "shoe", "sock", "fork", "pencil", "ruler", "ball", "tube", "funnel",
    "glove", "ring", "bolt", "spool", "chalk", "soap bar", "banana", "orange", "potato", "onion",
    "paintbrush", "toothbrush", "comb", "wallet", "notebook", "scissors", "clothespin", "cable",
    "plug", "lightbulb", "yogurt cup", "juice box", "salt shaker", "pepper grinder", "teabag",
    "cookie", "rubber duck", "toy truck", "puzzle piece", "domino", "chess piece", "coin",
    "marble", "vase", "flask", "test tube", "beaker", "pipette", "syringe", "spatula", "whisk",
    "ladle", "tongs", "sticky note", "envelope", "card", "bracelet", "watch", "headphones",
) + (
    # Nouns that are also verbs: a terse task opens with one ("file goes into tray 2"), and the
    # model must still read it as the object.
    "file", "iron", "saw", "drill", "stamp", "plant", "mop", "lock", "pump", "clip", "pin",
    "cap", "tape", "fan", "level", "set", "spray", "wrap", "roll", "squeeze bottle",
    "rattle", "whistle", "bell", "scoop", "peel", "sprout",
)
PLACES = (
    "bowl", "basket", "box", "tray", "crate", "shelf", "plate", "pot", "sink", "bucket", "jar",
    "mat", "rack", "stand", "holder", "dish", "pan", "bag", "case", "coaster", "saucer", "cart",
    "stool", "chair", "drawer", "cupboard", "hamper", "container", "pallet", "platform",
    "target zone", "goal area", "box lid", "cutting board", "dish rack", "pencil cup", "hook",
    "towel rail", "tool belt", "shoebox", "laundry basket", "toolbox", "fruit bowl", "cooler",
)
NUMBERED = ("tray", "crate", "box", "shelf", "slot", "bucket", "cup", "rack", "bowl", "drawer",
            "basket", "compartment", "bay", "zone", "pocket", "hook")
COLORS = ("red", "blue", "green", "yellow", "purple", "orange", "white", "black", "pink", "brown",
          "grey", "teal", "beige", "navy")
SIZES = ("small", "large", "tall", "short", "big", "tiny", "metal", "plastic", "glass", "striped",
         "left", "right", "front", "back", "leftmost", "rightmost", "middle", "empty", "full")
OPENABLE = ("drawer", "cabinet", "fridge", "oven", "cupboard", "wardrobe", "locker", "window",
            "hatch", "gate", "dishwasher", "safe", "toolbox", "mailbox", "closet", "chest",
            "freezer", "shutter", "laptop", "jewelry box", "suitcase", "pantry", "oven door",
            "fridge door", "car door", "lid of the box", "lid of the pot", "cooler lid")
PARTS = ("handle", "knob", "pull", "latch", "grip")
PART_WEIGHTS = (0.7, 0.1, 0.1, 0.05, 0.05)
TURNABLE = ("dial", "valve", "tap", "crank", "wheel", "faucet handle", "thermostat dial",
            "timer dial", "volume knob", "stove knob", "gas valve", "bottle cap", "jar lid",
            "screw cap", "key", "radio dial", "oven knob", "water valve", "steering wheel",
            "combination lock", "hand crank", "cap of the jar", "thumbscrew")
APPLIANCES = ("fan", "lamp", "radio", "heater", "oven", "stove", "water", "timer", "blender",
              "music", "pump", "mixer", "heater fan", "air vent", "coffee machine")
TOOLS = ("stick", "spatula", "broom", "ruler", "rod", "paddle", "scraper", "pole", "pusher",
         "ladle", "wooden spoon", "plunger", "rake", "hockey stick", "screwdriver", "mallet")
DIRECTIONS = ("forward", "backward", "to the left", "to the right", "away", "across the table",
              "toward you", "to the side", "to the edge", "back", "along the counter")
FIXTURES = ("panel", "gate", "hatch", "shutter", "screen", "window", "flap", "cover",
            "sliding door", "glass door", "pocket door", "barn door", "cupboard door", "drawer",
            "partition", "grille", "sash", "trapdoor", "cabinet door", "shoji screen")
PART_NOUNS = ("handle", "lever", "grip", "rail", "pull", "tab", "strap", "loop", "ring", "knob",
              "hook", "latch", "rod", "post")
PART_PLACES = ("left", "right", "leftmost", "rightmost", "top", "bottom", "upper", "lower",
               "middle", "front", "inner", "outer", "second", "top left", "bottom right")
PART_LOOKS = ("vertical", "horizontal", "long", "short", "round", "brass", "metal", "wooden",
              "chrome", "curved", "flat", "black", "silver", "thin", "wide")
USE_VERBS = ("switch on", "start", "dim", "adjust", "set", "power", "turn on", "control",
             "open", "regulate", "reset", "tune")


@dataclass(frozen=True)
class Example:
    description: str
    labels: tuple[str, ...]
    plan: Plan

    @property
    def reply(self) -> str:
        """The plan as the local decoder writes it."""
        return "[" + ", ".join(str(Step(r, c)) for r, c in self.plan) + "]"


class _Draw:
    """Random choices of one example; remembers the labels it used so distractors differ."""

    def __init__(self, rng: random.Random):
        self.rng = rng
        self.used: set[str] = set()
        self.siblings: list[str] = []
        """Labels that look like the ones drawn (other colours, other numbers): distractors."""
        self.present: list[str] = []
        """Things the description names that are not in the plan: always in the scene."""

    def pick(self, options, avoid=()) -> str:
        choice = self.rng.choice([o for o in options if o not in self.used and o not in avoid])
        self.used.add(choice)
        return choice

    def thing(self, pool=THINGS) -> str:
        """An object, sometimes with a colour or size, and then with a sibling distractor."""
        noun = self.pick(pool)
        r = self.rng.random()
        if r < 0.35:
            return self._variant(noun, COLORS)
        if r < 0.5:
            return self._variant(noun, SIZES)
        return noun

    def _variant(self, noun: str, adjectives) -> str:
        a, b = self.rng.sample(adjectives, 2)
        self.siblings.append(f"{b} {noun}")
        return f"{a} {noun}"

    def place(self) -> str:
        """A destination: a plain or coloured one, or one of several numbered ones."""
        r = self.rng.random()
        if r < 0.3:
            noun = self.pick(NUMBERED)
            n = self.rng.randint(2, 5)
            k = self.rng.randint(1, n)
            self.siblings.extend(f"{noun} {i}" for i in range(1, n + 1) if i != k)
            return f"{noun} {k}"
        return self.thing(PLACES)


def _the(draw: _Draw, noun: str) -> str:
    """Most descriptions say "the"; terse ones do not, nor most numbered places ("into tray 2")."""
    bare = 0.7 if noun[-1].isdigit() else 0.15
    return noun if draw.rng.random() < bare else f"the {noun}"


def _carry(moves: Iterable[tuple[str, str]]) -> Plan:
    """Each (object, destination) in turn: grasp the object, place it at the destination."""
    return tuple(step for o, c in moves for step in ((o, "grasp"), (c, "place")))


def _pick(d: _Draw) -> tuple[str, Plan]:
    o = d.thing()
    if d.rng.random() < 0.35:
        c = d.place()
        d.present.append(c)
        form = d.rng.choice(("take {o} out of {c}", "remove {o} from {c}", "lift {o} from {c}",
                             "pull {o} out of {c}", "grab {o} from {c}", "take {o} off {c}",
                             "pick {o} up from {c}", "lift {o} out of {c}"))
        return form.format(o=_the(d, o), c=_the(d, c)), ((o, "grasp"),)
    form = d.rng.choice(("lift {o}", "pick up {o}", "grab {o}", "raise {o}", "pick {o} up",
                         "take {o}", "hold {o} up", "get {o}", "lift up {o}", "grasp {o}",
                         "pick up {o} and lift it", "raise {o} off the table", "fetch {o}"))
    return form.format(o=_the(d, o)), ((o, "grasp"),)


MOVE_FORMS = ("put {o} in {c}", "put {o} on {c}", "place {o} in {c}", "place {o} on {c}",
              "{o} goes into {c}", "{o} goes on {c}", "{o} goes in {c}", "move {o} to {c}",
              "move {o} onto {c}", "move {o} into {c}", "drop {o} into {c}", "stack {o} on {c}",
              "set {o} on {c}", "transfer {o} to {c}", "carry {o} to {c}", "insert {o} into {c}",
              "hang {o} on {c}", "{o} belongs in {c}", "put {o} into {c}", "place {o} onto {c}",
              "bring {o} to {c}", "load {o} into {c}", "pick up {o} and put it in {c}",
              "grab {o} and place it on {c}", "{o} into {c}", "{o} onto {c}",
              "pick {o} up and drop it in {c}", "{o} should go in {c}", "fit {o} onto {c}")


def _move(d: _Draw) -> tuple[str, Plan]:
    o, c = d.thing(), d.place()
    form = d.rng.choice(MOVE_FORMS)
    return form.format(o=_the(d, o), c=_the(d, c)), ((o, "grasp"), (c, "place"))


def _moves(d: _Draw) -> tuple[str, Plan]:
    """Two or three objects, each to its own place, in the order stated."""
    n = 2 if d.rng.random() < 0.85 else 3
    pairs = [(d.thing(), d.place()) for _ in range(n)]
    short = d.rng.choice(("{o} in {c}", "{o} on {c}", "{o} into {c}", "{o} to {c}"))
    first = d.rng.choice(MOVE_FORMS[:16])
    joiner = d.rng.choice((", ", " and ", ", then ", ", and ", "; "))
    clauses = [first.format(o=_the(d, o), c=_the(d, c)) for o, c in pairs[:1]]
    for o, c in pairs[1:]:
        form = d.rng.choice((short, first))
        clauses.append(form.format(o=_the(d, o), c=_the(d, c)))
    text = joiner.join(clauses) if n == 2 else ", ".join(clauses[:-1]) + joiner + clauses[-1]
    if d.rng.random() < 0.15:
        text = "first " + text
    return text, _carry(pairs)


def _held(d: _Draw) -> tuple[str, Plan]:
    o, c = d.thing(), d.place()
    d.present.append(o)
    form = d.rng.choice((
        "put {o}, which is already in your hand, on {c}",
        "move {o}, which is already in your hand, into {c}",
        "you are holding {o}; put it in {c}", "you are holding {o}: place it on {c}",
        "{o} is already in the gripper; place it in {c}", "insert {o} you are holding into {c}",
        "place {o} you already hold onto {c}", "the gripper holds {o}, put it on {c}",
        "with {o} already grasped, move it to {c}", "drop {o} in your hand into {c}",
        "holding {o}. put it in {c}", "{o} in hand: place it on {c}", "holding {o}, drop it in {c}",
        "the robot has {o} in its gripper. set it on {c}", "still holding {o}, put it into {c}"))
    return form.format(o=_the(d, o), c=_the(d, c)), ((c, "place"),)


def _push(d: _Draw) -> tuple[str, Plan]:
    o = d.thing(THINGS + ("chair", "stool", "cart", "crate", "box", "puck", "cooler"))
    if d.rng.random() < 0.4:
        goal = d.place()
        d.present.append(goal)
        form = d.rng.choice(("push {o} onto {g}", "push {o} into {g}", "push {o} toward {g}",
                             "push {o} against {g}", "slide {o} onto {g}", "slide {o} to {g}",
                             "nudge {o} toward {g}", "shove {o} to {g}", "push {o} to {g}",
                             "slide {o} along the table to {g}", "push {o} next to {g}"))
        return form.format(o=_the(d, o), g=_the(d, goal)), ((o, "push"),)
    form = d.rng.choice(("push {o} {dir}", "slide {o} {dir}", "move {o} {dir}",
                         "nudge {o} {dir}", "shove {o} {dir}", "push {o}", "nudge {o}",
                         "give {o} a push", "roll {o} {dir}", "push {o} a little {dir}"))
    text = form.format(o=_the(d, o), dir=d.rng.choice(DIRECTIONS))
    return text, ((o, "push"),)


def _tool_push(d: _Draw) -> tuple[str, Plan]:
    tool, o = d.thing(TOOLS), d.thing()
    form = d.rng.choice((
        "use {t} to push {o}", "push {o} with {t}", "with {t}, push {o}",
        "use {t} to knock {o} over", "use {t} to poke {o}", "use {t} to push {o} {dir}",
        "take {t} and push {o}", "use {t} to sweep {o} away", "tap {o} with {t}",
        "use {t} to nudge {o} {dir}", "push {o} {dir} using {t}", "pick up {t} and push {o}",
        "use {t} to push {o} into {g}", "use {t} to push {o} onto {g}", "push {o} to {g} with {t}",
        "use {t} to sweep {o} into {g}", "with {t}, push {o} toward {g}"))
    goal = d.place() if "{g}" in form else ""
    if goal:
        d.present.append(goal)
    text = form.format(t=_the(d, tool), o=_the(d, o), g=_the(d, goal) if goal else "",
                       dir=d.rng.choice(DIRECTIONS))
    return text, ((tool, "grasp"), (o, "push"))


def _open_close(d: _Draw) -> tuple[str, Plan]:
    """Acts on the part the hand holds. The prompt does not list the scene, so the model cannot
    know whether a handle is there: it learns to prefer one always, and the grammar falls back
    to the whole when the scene has none."""
    whole = d.pick(OPENABLE)
    if not whole.startswith("lid") and d.rng.random() < 0.3:  # one of several: "the left drawer"
        whole = d._variant(whole, PART_PLACES[:12])
    opening = d.rng.random() < 0.6
    part = None
    if not whole.startswith("lid"):
        part = f"{whole} {d.rng.choices(PARTS, weights=PART_WEIGHTS)[0]}"
        d.siblings.append(whole)
    plan = ((part or whole, "open" if opening else "close"),)
    if part and d.rng.random() < 0.3:
        forms = (("use {p} to open {w}", "pull {p} to open {w}", "open {w} by its handle",
                  "use {p} to slide {w} open", "grab {p} and open {w}") if opening else
                 ("use {p} to close {w}", "push {p} to shut {w}", "close {w} with {p}"))
        return d.rng.choice(forms).format(p=_the(d, part), w=_the(d, whole)), plan
    forms = (("open {w}", "pull {w} open", "swing {w} open", "slide {w} open", "open up {w}",
              "lift {w} open", "pull open {w}", "get {w} open") if opening else
             ("close {w}", "shut {w}", "push {w} closed", "swing {w} shut", "slide {w} closed",
              "push {w} shut", "close up {w}"))
    return d.rng.choice(forms).format(w=_the(d, whole)), plan


def _use_part(d: _Draw) -> tuple[str, Plan]:
    """A fixture worked through one of its parts, named by where and how it looks ("use the
    lower brass lever to slide the panel"): the part is not a tool to grasp first but the place
    the hand acts, so the one step opens or closes it. A bare "slide"/"swing" opens: fixtures
    start shut."""
    whole = d.pick(FIXTURES)
    d.present.append(whole)
    noun = d.rng.choice(PART_NOUNS)
    place, other = d.rng.sample(PART_PLACES, 2)
    look = d.rng.choice(("", "", f"{d.rng.choice(PART_LOOKS)} "))
    part = f"{place} {look}{noun}"
    d.siblings.append(f"{other} {look}{noun}")
    opening = d.rng.random() < 0.7
    verbs = (("slide {w}", "open {w}", "pull {w} open", "swing {w}", "slide {w} open",
              "swing {w} open", "lift {w}", "pull open {w}") if opening else
             ("close {w}", "shut {w}", "slide {w} shut", "push {w} closed", "swing {w} shut"))
    verb = d.rng.choice(verbs).format(w=_the(d, whole))
    form = d.rng.choice(("use {p} to {v}", "{v} using {p}", "{v} with {p}", "grab {p} and {v}",
                         "with {p}, {v}", "hold {p} and {v}", "take {p} to {v}"))
    return form.format(p=_the(d, part), v=verb), ((part, "open" if opening else "close"),)


def _terse(d: _Draw) -> tuple[str, Plan]:
    """Robotics-benchmark shorthand: bare nouns, numbered places, clauses run together
    ("sponge goes into tray 2, spoon in tray 3")."""
    pairs = [(d.pick(THINGS), d.place()) for _ in range(1 if d.rng.random() < 0.6 else 2)]
    first = d.rng.choice(("{o} goes into {c}", "{o} goes in {c}", "{o} goes on {c}",
                          "{o} into {c}", "{o} belongs in {c}",
                          "{o} to {c}", "{o} in {c}"))
    clauses = [first.format(o=pairs[0][0], c=pairs[0][1])]
    for o, c in pairs[1:]:
        form = d.rng.choice(("{o} in {c}", "{o} into {c}", "{o} goes into {c}", "{o} on {c}"))
        clauses.append(form.format(o=o, c=c))
    return d.rng.choice((", ", " and ", "; ")).join(clauses), _carry(pairs)


def _turn(d: _Draw) -> tuple[str, Plan]:
    k = d.thing(TURNABLE)
    if d.rng.random() < 0.35:
        form = d.rng.choice(("use {k} to {v} {a}", "turn {k} to {v} {a}", "{v} {a} with {k}",
                             "rotate {k} to {v} {a}", "use {k} to {v} {a} on"))
        appliance = d.pick(APPLIANCES)
        text = form.format(k=_the(d, k), v=d.rng.choice(USE_VERBS), a=_the(d, appliance))
        d.present.append(appliance)
        return text, ((k, "turn"),)
    form = d.rng.choice(("turn {k}", "rotate {k}", "twist {k}", "spin {k}", "turn {k} clockwise",
                         "rotate {k} counterclockwise", "twist {k} a quarter turn",
                         "turn {k} to the left", "turn {k} all the way", "crank {k}",
                         "give {k} a twist", "rotate {k} by 90 degrees", "unscrew {k}"))
    return form.format(k=_the(d, k)), ((k, "turn"),)


def _in_place(d: _Draw) -> tuple[str, Plan]:
    """An object named by where it is: the label is the whole phrase ("cup in sink")."""
    o, where = d.pick(THINGS), d.thing(PLACES)
    prep = d.rng.choice(("in", "on", "in", "on", "by", "near", "under", "next to"))
    label = f"{o} {prep} {where}"
    d.present.append(where)
    if d.rng.random() < 0.2:
        form = d.rng.choice(("push the {o} {p} the {w} {dir}", "nudge the {o} {p} the {w} {dir}",
                             "slide the {o} {p} the {w} {dir}"))
        return (form.format(o=o, p=prep, w=where, dir=d.rng.choice(DIRECTIONS)),
                ((label, "push"),))
    if d.rng.random() < 0.5:
        goal = d.place()
        form = d.rng.choice(("move the {o} {p} the {w} into {g}", "move the {o} {p} the {w} to {g}",
                             "put the {o} {p} the {w} on {g}", "take the {o} {p} the {w} to {g}"))
        text = form.format(o=o, p=prep, w=where, g=_the(d, goal))
        return text, ((label, "grasp"), (goal, "place"))
    form = d.rng.choice(("pick up the {o} {p} the {w}", "lift the {o} {p} the {w}",
                         "grab the {o} {p} the {w}"))
    return form.format(o=o, p=prep, w=where), ((label, "grasp"),)


def _with_mark(d: _Draw) -> tuple[str, Plan]:
    """A label that is a whole descriptive phrase ("dial with the white mark")."""
    color = d.rng.choice(COLORS)
    mark = d.rng.choice(("mark", "tip", "stripe", "dot", "cap", "label", "sticker", "band"))
    position = d.rng.choice(("", "top left ", "top right ", "bottom left ", "bottom right ",
                             "front ", "back ", "second ", "leftmost ", "rightmost "))
    if d.rng.random() < 0.5:
        noun = d.pick(("dial", "valve", "tap", "wheel", "crank", "thermostat"))
        label = f"{position}{noun} with the {color} {mark}"
        verb = d.rng.choice(("rotate", "turn", "twist", "spin"))
        d.siblings.append(f"{noun} with the {d.rng.choice(COLORS)} {mark}")
        return f"{verb} the {label}", ((label, "turn"),)
    noun = d.pick(THINGS)
    label = f"{position}{noun} with the {color} {mark}"
    d.siblings.append(f"{position}{noun}".strip())
    return f"{d.rng.choice(('lift', 'pick up', 'grab'))} the {label}", ((label, "grasp"),)


def _then(d: _Draw) -> tuple[str, Plan]:
    """Two tasks in a row, joined by "and" or "then". After a pick the hand is full: what
    follows needs no grasp (a push, a turn, an open or close)."""
    first = d.rng.choice((_push, _turn, _open_close, _move, _pick, _use_part))
    hand_free = first is not _pick
    second = d.rng.choice((_pick, _push, _turn, _open_close, _move, _use_part) if hand_free
                          else (_push, _turn, _open_close, _use_part))
    a, plan_a = first(d)
    b, plan_b = second(d)
    joiner = d.rng.choice((", then ", " and then ", " and ", ", and then ", "; then ", ". then ",
                           ", after that "))
    if d.rng.random() < 0.15:
        a = "first " + a
    return a + joiner + b, plan_a + plan_b


def _gather(d: _Draw) -> tuple[str, Plan]:
    """Several objects to one place, each its own grasp and place, in the order named."""
    things = [d.thing() for _ in range(d.rng.choice((2, 2, 3)))]
    c = d.place()
    named = [_the(d, o) for o in things]
    listed = ", ".join(named[:-1]) + d.rng.choice((" and ", ", and ")) + named[-1]
    form = d.rng.choice(("put {l} in {c}", "place {l} into {c}", "move {l} onto {c}",
                         "{l} go into {c}", "put {l} on {c}, in that order",
                         "drop {l} into {c}", "stack {l} on {c}", "load {l} into {c}"))
    return form.format(l=listed, c=_the(d, c)), _carry((o, c) for o in things)


FAMILIES: tuple[tuple[Callable[[_Draw], tuple[str, Plan]], float], ...] = (
    (_pick, 0.14), (_move, 0.2), (_moves, 0.13), (_held, 0.06), (_push, 0.1),
    (_tool_push, 0.06), (_open_close, 0.1), (_turn, 0.09), (_in_place, 0.05),
    (_with_mark, 0.03), (_then, 0.07), (_use_part, 0.04), (_terse, 0.05), (_gather, 0.04))


def _distractors(d: _Draw, taken: set[str]) -> list[str]:
    """1-3 look-alikes of what the task names, and 0-2 unrelated objects."""
    extra = [s for s in dict.fromkeys(d.siblings) if s not in taken]
    extra = d.rng.sample(extra, min(len(extra), d.rng.randint(1, 3)))
    for _ in range(d.rng.randint(0, 2)):
        extra.append(d.pick(THINGS + PLACES, avoid=taken | set(extra)))
    return extra


def _describe_more(d: _Draw, text: str, labels: list[str], plan: Plan) -> str:
    """Sometimes the description says more than the scene's label ("the round dial" for a
    label "dial"): labels come from whatever names the scene, and are often terse."""
    for label in dict.fromkeys(r for r, _ in plan):
        others = [other for other in labels if other != label and label in other]
        mentions = re.findall(rf"\b{re.escape(label)}\b", text)
        if " " in label or others or len(mentions) != 1 or d.rng.random() > 0.12:
            continue
        extra = d.rng.choice(COLORS + SIZES + ("round", "square", "flat", "old", "new"))
        text = re.sub(rf"\b{re.escape(label)}\b", f"{extra} {label}", text, count=1)
    return text


def example(rng: random.Random) -> Example:
    d = _Draw(rng)
    family = rng.choices([f for f, _ in FAMILIES], weights=[w for _, w in FAMILIES])[0]
    text, plan = family(d)
    labels = list(dict.fromkeys([r for r, _ in plan] + d.present))
    labels += _distractors(d, set(labels))
    text = _describe_more(d, text, labels, plan)
    rng.shuffle(labels)
    if rng.random() < 0.25:
        text = text[0].upper() + text[1:]
    if rng.random() < 0.8:
        text += "."
    return Example(text, tuple(labels), plan)


def examples(n: int, seed: int = 0) -> Iterator[Example]:
    """`n` examples, the same for the same seed."""
    rng = random.Random(seed)
    for _ in range(n):
        yield example(rng)
