"""Held-out planner cases for `eval_planner.py`: (description, scene labels, expected plan).

Each INDEPENDENT set was written by a different agent that never saw the planner, its generator
(`psl_ms.planning.synthetic`) or the other sets, and was added before any model was scored on
it. What each has been used for since (BENCHMARKS.md, "Planner accuracy"):
FRESH: held out from the few-shot settings; its misses guided the first generator.
INDEPENDENT: the first generator's test set; one of its misses guided generator v3.
INDEPENDENT_2: its misses guided generator v4, and it is in the rule that chose the default.
INDEPENDENT_3: never in a rule nor a source of generator changes: the figure for new text. It
has been scored for seven adapters, and v4's lead on it was one reason a second v4 seed was
trained, so it is not as clean as when it was written.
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


INDEPENDENT_2: tuple[Case, ...] = (
    # pick
    ("grab blue marker", ("red marker", "blue marker", "eraser"), (("blue marker", "grasp"),)),
    (
        "Take the test tube out of the rack.",
        ("test tube", "test tube rack", "beaker"),
        (("test tube", "grasp"),),
    ),
    (
        "Would you lift the cup in the sink for me?",
        ("cup in the sink", "cup on the counter", "sink"),
        (("cup in the sink", "grasp"),),
    ),
    # single move
    (
        "spoon goes into tray 2.",
        ("tray 1", "tray 2", "spoon", "fork"),
        (("spoon", "grasp"), ("tray 2", "place")),
    ),
    (
        "Set the glass on the coaster.",
        ("glass", "mug", "coaster"),
        (("glass", "grasp"), ("coaster", "place")),
    ),
    (
        "Could you place the pipette in the left holder?",
        ("pipette", "left holder", "right holder"),
        (("pipette", "grasp"), ("left holder", "place")),
    ),
    (
        "Move the mug on the desk to the shelf.",
        ("mug on the desk", "mug by the sink", "shelf"),
        (("mug on the desk", "grasp"), ("shelf", "place")),
    ),
    # two or three objects
    (
        "Put the apple in the basket, then the orange in the basket too.",
        ("apple", "orange", "basket", "plate"),
        (("apple", "grasp"), ("basket", "place"), ("orange", "grasp"), ("basket", "place")),
    ),
    (
        "pen into pencil cup; ruler into desk tray.",
        ("pen", "ruler", "pencil cup", "desk tray", "notebook"),
        (("pen", "grasp"), ("pencil cup", "place"), ("ruler", "grasp"), ("desk tray", "place")),
    ),
    (
        "Place the fork, the knife, and the spoon into the cutlery tray, in that order.",
        ("fork", "knife", "spoon", "cutlery tray"),
        (
            ("fork", "grasp"),
            ("cutlery tray", "place"),
            ("knife", "grasp"),
            ("cutlery tray", "place"),
            ("spoon", "grasp"),
            ("cutlery tray", "place"),
        ),
    ),
    (
        "First put the flask on the shelf, then put the funnel in the sink.",
        ("flask", "funnel", "shelf", "sink"),
        (("flask", "grasp"), ("shelf", "place"), ("funnel", "grasp"), ("sink", "place")),
    ),
    # held object
    ("You are holding the lid; set it on the pot.", ("lid", "pot", "pan"), (("pot", "place"),)),
    (
        "Place the battery, which is already in your hand, into the charger.",
        ("battery", "charger", "remote"),
        (("charger", "place"),),
    ),
    (
        "holding the towel. drop it in the laundry basket.",
        ("towel", "laundry basket", "chair"),
        (("laundry basket", "place"),),
    ),
    (
        "The robot is already holding the red cup. Put it on the shelf above the sink.",
        ("red cup", "blue cup", "shelf above the sink", "shelf below the sink"),
        (("shelf above the sink", "place"),),
    ),
    # push
    (
        "Nudge the box by the window toward the wall.",
        ("box by the window", "box by the bed", "wall"),
        (("box by the window", "push"),),
    ),
    (
        "slide the plate toward the edge of the counter",
        ("plate", "bowl", "counter"),
        (("plate", "push"),),
    ),
    (
        "push yellow ball into goal",
        ("yellow ball", "white ball", "goal"),
        (("yellow ball", "push"),),
    ),
    ("Shove the toolbox under the bench.", ("toolbox", "bench", "drill"), (("toolbox", "push"),)),
    # tool push
    (
        "Use the stick to push the ball.",
        ("stick", "ball", "basket"),
        (("stick", "grasp"), ("ball", "push")),
    ),
    (
        "With the broom, push the crumpled paper toward the dustpan.",
        ("broom", "crumpled paper", "dustpan"),
        (("broom", "grasp"), ("crumpled paper", "push")),
    ),
    (
        "use spatula to slide the pancake to the edge of the griddle",
        ("spatula", "pancake", "griddle", "whisk"),
        (("spatula", "grasp"), ("pancake", "push")),
    ),
    (
        "Push the glass vial toward the rack using the long rod.",
        ("long rod", "short rod", "glass vial", "rack"),
        (("long rod", "grasp"), ("glass vial", "push")),
    ),
    # open/close with handle label
    ("Open the oven.", ("oven", "oven handle", "stove"), (("oven handle", "open"),)),
    (
        "close the fridge",
        ("fridge", "fridge handle", "freezer handle"),
        (("fridge handle", "close"),),
    ),
    (
        "Shut the dishwasher.",
        ("dishwasher", "dishwasher handle", "sink"),
        (("dishwasher handle", "close"),),
    ),
    # open/close without handle label
    ("Open up the laptop.", ("laptop", "mouse", "notebook"), (("laptop", "open"),)),
    ("Open the cupboard.", ("cupboard", "plate", "cup"), (("cupboard", "open"),)),
    ("Close the window.", ("window", "curtain", "window sill"), (("window", "close"),)),
    # fixture part named in the description
    (
        "Pull the lower lever to open the vent.",
        ("vent", "upper lever", "lower lever"),
        (("lower lever", "open"),),
    ),
    (
        "pull the left strap to close the backpack flap",
        ("backpack flap", "left strap", "right strap"),
        (("left strap", "close"),),
    ),
    (
        "Open the toolbox lid by lifting its front latch.",
        ("toolbox lid", "front latch", "rear latch"),
        (("front latch", "open"),),
    ),
    (
        "Use the release tab to open the printer tray.",
        ("printer tray", "release tab", "printer"),
        (("release tab", "open"),),
    ),
    # turn
    (
        "TWIST THE LEFT STOVE KNOB.",
        ("left stove knob", "right stove knob", "stove"),
        (("left stove knob", "turn"),),
    ),
    (
        "Rotate the thermostat dial to warm up the room.",
        ("thermostat dial", "thermostat", "lamp"),
        (("thermostat dial", "turn"),),
    ),
    (
        "Turn on the sink by rotating the valve with the blue stripe.",
        ("valve with the blue stripe", "valve with the red stripe", "sink"),
        (("valve with the blue stripe", "turn"),),
    ),
    # chained
    (
        "Open the drawer, then pick up the key.",
        ("drawer", "drawer handle", "key", "coin"),
        (("drawer handle", "open"), ("key", "grasp")),
    ),
    (
        "first close the laptop, then put the charger in the bag",
        ("laptop", "charger", "bag", "phone"),
        (("laptop", "close"), ("charger", "grasp"), ("bag", "place")),
    ),
    (
        "Turn the faucet knob, then push the soap dish aside.",
        ("faucet knob", "faucet", "soap dish", "sponge"),
        (("faucet knob", "turn"), ("soap dish", "push")),
    ),
    (
        "Pick up the remote and then open the cupboard.",
        ("remote", "cupboard", "cupboard handle", "sofa"),
        (("remote", "grasp"), ("cupboard handle", "open")),
    ),
)
"""A development and selection set now (see the module's docstring)."""


INDEPENDENT_3: tuple[Case, ...] = (
    # pick
    ("Pick up the blue mug.", ("blue mug", "red mug", "coaster"), (("blue mug", "grasp"),)),
    ("lift stapler", ("stapler", "tape dispenser"), (("stapler", "grasp"),)),
    (
        "Could you please take the screwdriver out of the toolbox?",
        ("screwdriver", "toolbox", "pliers"),
        (("screwdriver", "grasp"),),
    ),
    # single move
    ("put spoon in drawer", ("spoon", "drawer", "fork"), (("spoon", "grasp"), ("drawer", "place"))),
    (
        "Place the beaker on the hot plate.",
        ("beaker", "hot plate", "test tube rack"),
        (("beaker", "grasp"), ("hot plate", "place")),
    ),
    (
        "Move the trowel onto the potting bench, please",
        ("trowel", "potting bench", "watering jug"),
        (("trowel", "grasp"), ("potting bench", "place")),
    ),
    # multi-object moves
    (
        "Put the apple and then the pear into the fruit bowl.",
        ("apple", "pear", "fruit bowl", "banana"),
        (("apple", "grasp"), ("fruit bowl", "place"), ("pear", "grasp"), ("fruit bowl", "place")),
    ),
    (
        "Move the red pen to the pencil cup and the eraser to the tray.",
        ("red pen", "black pen", "eraser", "pencil cup", "tray"),
        (("red pen", "grasp"), ("pencil cup", "place"), ("eraser", "grasp"), ("tray", "place")),
    ),
    (
        "load glasses onto dish rack: small first, then medium, then large",
        ("small glass", "medium glass", "large glass", "dish rack"),
        (
            ("small glass", "grasp"),
            ("dish rack", "place"),
            ("medium glass", "grasp"),
            ("dish rack", "place"),
            ("large glass", "grasp"),
            ("dish rack", "place"),
        ),
    ),
    # object already held
    (
        "You're already holding the cup; set it down on the saucer.",
        ("cup", "saucer", "teapot"),
        (("saucer", "place"),),
    ),
    (
        "The sandpaper is in the gripper. Place it in the workbench tray.",
        ("sandpaper", "workbench tray", "vise"),
        (("workbench tray", "place"),),
    ),
    (
        "gripper already holds the seed packet -- drop it in the WICKER basket",
        ("seed packet", "wicker basket", "plastic basket"),
        (("wicker basket", "place"),),
    ),
    # push
    (
        "Push the cutting board toward the wall.",
        ("cutting board", "wall", "knife"),
        (("cutting board", "push"),),
    ),
    ("nudge mouse left", ("mouse", "keyboard", "monitor"), (("mouse", "push"),)),
    (
        "Slide the yellow box over to the green mat, would you?",
        ("yellow box", "blue box", "green mat"),
        (("yellow box", "push"),),
    ),
    # tool push
    (
        "Use the spatula to push the pancake onto the plate.",
        ("spatula", "pancake", "plate"),
        (("spatula", "grasp"), ("pancake", "push")),
    ),
    (
        "With the ruler, nudge the coin closer to the desk edge.",
        ("ruler", "coin", "desk edge"),
        (("ruler", "grasp"), ("coin", "push")),
    ),
    (
        "Grab the rake and use it to shove the tennis ball out from under the shed",
        ("rake", "tennis ball", "shed"),
        (("rake", "grasp"), ("tennis ball", "push")),
    ),
    # open/close, handle label present
    (
        "Open the fridge.",
        ("fridge", "fridge handle", "freezer handle"),
        (("fridge handle", "open"),),
    ),
    ("close cabinet", ("cabinet", "cabinet handle", "counter"), (("cabinet handle", "close"),)),
    (
        "Please open the top drawer of the filing cabinet.",
        ("top drawer", "top drawer handle", "bottom drawer handle"),
        (("top drawer handle", "open"),),
    ),
    (
        "Shut the dishwasher when you get a chance.",
        ("dishwasher", "dishwasher handle", "sink"),
        (("dishwasher handle", "close"),),
    ),
    # open/close, no handle label
    ("Open the laptop.", ("laptop", "charger"), (("laptop", "open"),)),
    ("close the jewelry box", ("jewelry box", "ring"), (("jewelry box", "close"),)),
    ("Could you open the window, please?", ("window", "curtain"), (("window", "open"),)),
    # fixture part named
    (
        "Pull the lever to open the recycling chute.",
        ("recycling chute", "chute lever"),
        (("chute lever", "open"),),
    ),
    (
        "Close the suitcase using its latch.",
        ("suitcase", "suitcase latch", "passport"),
        (("suitcase latch", "close"),),
    ),
    (
        "open backpack by pulling the zipper tab",
        ("backpack", "zipper tab", "water bottle"),
        (("zipper tab", "open"),),
    ),
    (
        "Fasten the strap to close the camera bag.",
        ("camera bag", "strap", "lens"),
        (("strap", "close"),),
    ),
    # turn
    (
        "Turn the thermostat dial up a notch.",
        ("thermostat dial", "thermostat"),
        (("thermostat dial", "turn"),),
    ),
    ("twist off the bottle cap", ("bottle cap", "water bottle"), (("bottle cap", "turn"),)),
    (
        "Rotate the hose valve to shut off the garden hose.",
        ("hose valve", "garden hose", "sprinkler"),
        (("hose valve", "turn"),),
    ),
    (
        "TURN FRONT LEFT KNOB ON THE STOVE",
        ("front left knob", "front right knob", "stove"),
        (("front left knob", "turn"),),
    ),
    # chained tasks
    (
        "Open the pantry cupboard, then put the honey jar inside.",
        ("pantry cupboard", "pantry cupboard handle", "honey jar"),
        (("pantry cupboard handle", "open"), ("honey jar", "grasp"), ("pantry cupboard", "place")),
    ),
    (
        "Pick up the towel, hang it on the hook, then turn the tap.",
        ("towel", "hook", "tap"),
        (("towel", "grasp"), ("hook", "place"), ("tap", "turn")),
    ),
    (
        "First push the chair aside; then grab the notebook.",
        ("chair", "notebook", "desk"),
        (("chair", "push"), ("notebook", "grasp")),
    ),
    (
        "put the scissors in the desk drawer and close it",
        ("scissors", "desk drawer", "desk drawer handle"),
        (("scissors", "grasp"), ("desk drawer", "place"), ("desk drawer handle", "close")),
    ),
    # phrase labels
    (
        "Pick up the mug next to the sink.",
        ("mug next to the sink", "mug on the shelf", "sink"),
        (("mug next to the sink", "grasp"),),
    ),
    (
        "Move the box marked fragile onto the cart.",
        ("box marked fragile", "plain box", "cart"),
        (("box marked fragile", "grasp"), ("cart", "place")),
    ),
    (
        "push the bucket by the fence",
        ("bucket by the fence", "bucket by the shed", "fence"),
        (("bucket by the fence", "push"),),
    ),
)
"""The test set: no rule or generator change came from it (see the module docstring)."""
