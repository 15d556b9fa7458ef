"""Held-out planner cases for `eval_planner.py`: (description, scene labels, expected plan).

INDEPENDENT has been used for scoring only. FRESH was held out from the few-shot settings, but
its misses (with the pool's) guided the synthetic generator (`psl_ms.planning.synthetic`): for
the fine-tuned planner it is a development set, and INDEPENDENT the test set.
"""

from __future__ import annotations

Case = tuple[str, tuple[str, ...], tuple[tuple[str, str], ...]]

FRESH: tuple[Case, ...] = (
    ("put the cube in the bin", ("cube", "bin"), (("cube", "grasp"), ("bin", "place"))),
    (
        "stack the red block on the blue block",
        ("red block", "blue block"),
        (("red block", "grasp"), ("blue block", "place")),
    ),
    ("open the cabinet", ("cabinet", "cabinet handle"), (("cabinet handle", "open"),)),
    ("pick up the banana.", ("banana", "plate"), (("banana", "grasp"),)),
    (
        "the carrot goes into the pot.",
        ("pot", "carrot", "knife"),
        (("carrot", "grasp"), ("pot", "place")),
    ),
    ("turn the valve.", ("pipe", "valve"), (("valve", "turn"),)),
    ("push the puck to the goal.", ("goal", "puck"), (("puck", "push"),)),
    ("close the microwave.", ("microwave door", "table"), (("microwave door", "close"),)),
    (
        "place the mug on the coaster and the bowl in the sink.",
        ("sink", "bowl", "coaster", "mug"),
        (("mug", "grasp"), ("coaster", "place"), ("bowl", "grasp"), ("sink", "place")),
    ),
    (
        "the book goes on shelf 2.",
        ("book", "shelf 1", "shelf 2"),
        (("book", "grasp"), ("shelf 2", "place")),
    ),
    ("lift the yellow sponge.", ("yellow sponge", "sink"), (("yellow sponge", "grasp"),)),
    (
        "move the block onto the red square.",
        ("red square", "block"),
        (("block", "grasp"), ("red square", "place")),
    ),
)
"""Free-text descriptions with the plan a careful reader would write, written after the few-shot
settings were chosen; seen, and its misses used, while the synthetic generator was written."""


INDEPENDENT: tuple[Case, ...] = (
    (
        "put the pear in the bowl.",
        ("bowl", "pear", "spoon"),
        (("pear", "grasp"), ("bowl", "place")),
    ),
    ("grab the red mug", ("blue mug", "red mug", "coaster"), (("red mug", "grasp"),)),
    (
        "the sponge goes in the bucket",
        ("towel", "bucket", "sponge", "soap"),
        (("sponge", "grasp"), ("bucket", "place")),
    ),
    (
        "pliers into toolbox.",
        ("toolbox", "screwdriver", "pliers"),
        (("pliers", "grasp"), ("toolbox", "place")),
    ),
    (
        "Move the tennis ball to crate 2.",
        ("crate 1", "tennis ball", "crate 2", "racket"),
        (("tennis ball", "grasp"), ("crate 2", "place")),
    ),
    (
        "Put the apple in the basket, then put the lemon on the plate.",
        ("plate", "lemon", "basket", "apple", "knife"),
        (("apple", "grasp"), ("basket", "place"), ("lemon", "grasp"), ("plate", "place")),
    ),
    (
        "You're already holding the marker; drop it into the cup.",
        ("notebook", "cup", "marker"),
        (("cup", "place"),),
    ),
    (
        "push the green box to the left",
        ("yellow box", "green box", "tray"),
        (("green box", "push"),),
    ),
    (
        "Nudge the stapler a little closer to the monitor.",
        ("monitor", "stapler", "keyboard"),
        (("stapler", "push"),),
    ),
    (
        "use the spatula to push the pancake toward the edge of the pan",
        ("pan", "pancake", "oil bottle", "spatula"),
        (("spatula", "grasp"), ("pancake", "push")),
    ),
    ("open the top drawer", ("lamp", "bottom drawer", "top drawer"), (("top drawer", "open"),)),
    ("Open the fridge.", ("fridge", "egg carton", "fridge handle"), (("fridge handle", "open"),)),
    ("close the lid of the box", ("tape", "box", "lid of the box"), (("lid of the box", "close"),)),
    ("Shut the oven.", ("baking tray", "oven", "oven handle"), (("oven handle", "close"),)),
    (
        "turn the dial on the radio",
        ("headphones", "radio", "radio dial"),
        (("radio dial", "turn"),),
    ),
    ("Rotate the valve to stop the flow.", ("hose", "valve", "bucket"), (("valve", "turn"),)),
    (
        "Use the thermostat dial to raise the temperature",
        ("fan", "thermostat", "thermostat dial"),
        (("thermostat dial", "turn"),),
    ),
    ("twist the tap", ("sink", "tap", "sponge"), (("tap", "turn"),)),
    (
        "Pick up the screwdriver.",
        ("tape measure", "screwdriver", "pliers"),
        (("screwdriver", "grasp"),),
    ),
    (
        "lift the test tube out of the rack",
        ("rack", "beaker", "test tube"),
        (("test tube", "grasp"),),
    ),
    (
        "Take the battery out of the charger",
        ("charger", "battery", "cable"),
        (("battery", "grasp"),),
    ),
    (
        "Place the fork in the cutlery tray and the plate on the shelf.",
        ("shelf", "plate", "fork", "cup", "cutlery tray"),
        (("fork", "grasp"), ("cutlery tray", "place"), ("plate", "grasp"), ("shelf", "place")),
    ),
    (
        "move the blue marble to cup 3 and the white marble to cup 1",
        ("cup 1", "cup 2", "cup 3", "white marble", "blue marble"),
        (
            ("blue marble", "grasp"),
            ("cup 3", "place"),
            ("white marble", "grasp"),
            ("cup 1", "place"),
        ),
    ),
    (
        "The toothbrush belongs in the holder and the toothpaste goes on the counter.",
        ("counter", "toothpaste", "holder", "toothbrush", "mirror"),
        (
            ("toothbrush", "grasp"),
            ("holder", "place"),
            ("toothpaste", "grasp"),
            ("counter", "place"),
        ),
    ),
    (
        "First put the pipette in the stand, then put the flask on the hot plate",
        ("hot plate", "flask", "stand", "pipette", "goggles"),
        (("pipette", "grasp"), ("stand", "place"), ("flask", "grasp"), ("hot plate", "place")),
    ),
    (
        "stack the small bowl on the big bowl, then put the spoon in the small bowl",
        ("spoon", "big bowl", "small bowl", "napkin"),
        (
            ("small bowl", "grasp"),
            ("big bowl", "place"),
            ("spoon", "grasp"),
            ("small bowl", "place"),
        ),
    ),
    (
        "The robot has the glue stick in its gripper. Put it on the desk.",
        ("ruler", "desk", "glue stick"),
        (("desk", "place"),),
    ),
    (
        "while still holding the towel, hang it on the hook",
        ("mirror", "hook", "towel"),
        (("hook", "place"),),
    ),
    (
        "shove the laundry basket against the wall",
        ("wall", "laundry basket", "sock"),
        (("laundry basket", "push"),),
    ),
    (
        "Push the orange ball across the table.",
        ("purple ball", "table", "orange ball"),
        (("orange ball", "push"),),
    ),
    (
        "Grab the broom and sweep the crumpled paper toward the dustpan",
        ("dustpan", "crumpled paper", "broom"),
        (("broom", "grasp"), ("crumpled paper", "push")),
    ),
    ("open the cabinet", ("vase", "cabinet", "cabinet handle"), (("cabinet handle", "open"),)),
    (
        "Close the left drawer.",
        ("right drawer", "left drawer", "left drawer handle"),
        (("left drawer handle", "close"),),
    ),
    (
        "shut the washing machine lid",
        ("detergent", "washing machine", "washing machine lid"),
        (("washing machine lid", "close"),),
    ),
    (
        "get the yellow sticky note",
        ("pink sticky note", "yellow sticky note", "pen"),
        (("yellow sticky note", "grasp"),),
    ),
    (
        "Put the black pen in the pencil cup, and then the eraser in the tray.",
        ("tray", "red pen", "eraser", "pencil cup", "black pen"),
        (("black pen", "grasp"), ("pencil cup", "place"), ("eraser", "grasp"), ("tray", "place")),
    ),
    (
        "place the book on shelf 2",
        ("shelf 1", "book", "shelf 2", "bookend"),
        (("book", "grasp"), ("shelf 2", "place")),
    ),
    (
        "phone on charger pad.",
        ("charger pad", "phone", "wallet"),
        (("phone", "grasp"), ("charger pad", "place")),
    ),
    (
        "Turn the faucet handle to get warm water",
        ("soap", "faucet", "faucet handle"),
        (("faucet handle", "turn"),),
    ),
    (
        "Remove the dirty cup from the tray",
        ("tray", "dirty cup", "clean cup"),
        (("dirty cup", "grasp"),),
    ),
)
"""40 cases written by a separate agent that saw only the plan conventions and a list of words
to avoid (the benchmark's objects), never the generator, the examples or the planner; added
before any model was scored on them."""
