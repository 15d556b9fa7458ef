"""The paper's multi-stage Kitchen tasks (§C): the single tasks' elements chained in order.

Appendix F gives no description or plan for these; both are written here in its style (one
clause per element, its plan the singles' steps in the chain's order). Their suite is
`kitchen-multistage`, not `kitchen`: the planner's benchmark (`tasks.names.TASKS`) stays the
23 tasks Appendix F gives GPT-4's replies for.
"""

from __future__ import annotations

from ..base import register
from .scene import KitchenEnv, KitchenOracle

MS_SUITE = "kitchen-multistage"

_MICROWAVE = ("microwave door handle", "open")
_KETTLE = ("kettle", "push")
_LIGHT = ("knob", "turn")
_TOP_LEFT = ("top left burner with the red tip", "turn")
_SLIDE = ("rightmost vertical bar", "open")
_BOTTOM_RIGHT = ("bottom right burner", "turn")
_HINGE = ("hinge cabinet door handle", "open")
_TOP_RIGHT = ("top right burner", "turn")
_BOTTOM_LEFT = ("bottom left burner", "turn")
_CLOSE_MICROWAVE = ("microwave door handle", "close")


@register("KitchenMS3-v1", max_episode_steps=600)
class KitchenMS3Env(KitchenEnv):
    """**Task Description:**
    K-MS-3 (the paper's §C): move the kettle forward onto the back burner, flick the light
    switch, turn the top-left burner. The description and plan are ours, in Appendix F's
    style (the paper gives none).

    **Randomizations:**
    - as every kitchen task: the robot's initial joints, the kettle within ±1 cm / ±0.2 rad

    **Success Conditions:**
    - every element done, in the chain's order (each D4RL's test, counted once done and
      once the element before it is; `tasks.kitchen.scene`)
    """

    paper_name = "K-MS-3"
    aliases = ("KitchenMS3", "Kitchen-MS-3")
    suite = MS_SUITE
    ordered = True
    description = ("move the kettle forward, use the round knob to flick the light switch, then "
                   "rotate the top left burner with the red tip.")
    reference_plan = (_KETTLE, _LIGHT, _TOP_LEFT)
    elements = ("kettle", "light switch", "top left burner")


@register("KitchenMS4-v1", max_episode_steps=800)
class KitchenMS4Env(KitchenEnv):
    """**Task Description:**
    K-MS-4 (the paper's Table 3, chaining pre-trained policies): open the microwave, move the
    kettle, flick the light switch, slide the cabinet door. The paper does not list its four
    elements; these are D4RL's four-element kitchen task (`kitchen-complete` /
    `kitchen-partial`: microwave, kettle, light switch, slide cabinet). Description and plan
    are ours, in Appendix F's style.

    **Randomizations:**
    - as every kitchen task: the robot's initial joints, the kettle within ±1 cm / ±0.2 rad

    **Success Conditions:**
    - every element done, in any order, as D4RL counts them (each D4RL's test, counted
      once done; `tasks.kitchen.scene`)
    """

    paper_name = "K-MS-4"
    aliases = ("KitchenMS4", "Kitchen-MS-4")
    suite = MS_SUITE
    description = ("pull the microwave door open, move the kettle forward, use the round knob to "
                   "flick the light switch, then use the rightmost vertical bar to slide the "
                   "door.")
    reference_plan = (_MICROWAVE, _KETTLE, _LIGHT, _SLIDE)
    elements = ("microwave", "kettle", "light switch", "slide cabinet")


@register("KitchenMS5-v1", max_episode_steps=1000)
class KitchenMS5Env(KitchenEnv):
    """**Task Description:**
    K-MS-5 (the paper's §C): open the microwave, move the kettle, flick the light switch,
    turn the top-left burner, slide the cabinet door. Description and plan are ours, in
    Appendix F's style.

    **Randomizations:**
    - as every kitchen task: the robot's initial joints, the kettle within ±1 cm / ±0.2 rad

    **Success Conditions:**
    - every element done, in the chain's order (each D4RL's test, counted once done and
      once the element before it is; `tasks.kitchen.scene`)
    """

    paper_name = "K-MS-5"
    aliases = ("KitchenMS5", "Kitchen-MS-5")
    suite = MS_SUITE
    ordered = True
    description = ("pull the microwave door open, move the kettle forward, use the round knob to "
                   "flick the light switch, rotate the top left burner with the red tip, then "
                   "use the rightmost vertical bar to slide the door.")
    reference_plan = (_MICROWAVE, _KETTLE, _LIGHT, _TOP_LEFT, _SLIDE)
    elements = ("microwave", "kettle", "light switch", "top left burner", "slide cabinet")


@register("KitchenMS7-v1", max_episode_steps=1400)
class KitchenMS7Env(KitchenEnv):
    """**Task Description:**
    K-MS-7 (the paper's §C): K-MS-5, then turn the bottom-right burner and open the hinge
    cabinet (its right door, D4RL's goal (0, 1.45)). Description and plan are ours, in
    Appendix F's style.

    **Randomizations:**
    - as every kitchen task: the robot's initial joints, the kettle within ±1 cm / ±0.2 rad

    **Success Conditions:**
    - every element done, in the chain's order (each D4RL's test, counted once done and
      once the element before it is; `tasks.kitchen.scene`)
    """

    paper_name = "K-MS-7"
    aliases = ("KitchenMS7", "Kitchen-MS-7")
    suite = MS_SUITE
    ordered = True
    description = ("pull the microwave door open, move the kettle forward, use the round knob to "
                   "flick the light switch, rotate the top left burner with the red tip, use "
                   "the rightmost vertical bar to slide the door, rotate the bottom right "
                   "burner, then pull the hinge cabinet door open.")
    reference_plan = (_MICROWAVE, _KETTLE, _LIGHT, _TOP_LEFT, _SLIDE, _BOTTOM_RIGHT, _HINGE)
    elements = ("microwave", "kettle", "light switch", "top left burner", "slide cabinet",
                "bottom right burner", "hinge cabinet")


@register("KitchenMS10-v1", max_episode_steps=2000)
class KitchenMS10Env(KitchenEnv):
    """**Task Description:**
    K-MS-10 (the paper's §C): K-MS-7, then turn the top-right and bottom-left burners and
    close the microwave. Closing counts only once the microwave has been opened (D4RL's
    elements are each a goal to reach; shut is where the microwave starts). Description and
    plan are ours, in Appendix F's style.

    **Randomizations:**
    - as every kitchen task: the robot's initial joints, the kettle within ±1 cm / ±0.2 rad

    **Success Conditions:**
    - every element done, in the chain's order (each D4RL's test, counted once done and
      once the element before it is; `tasks.kitchen.scene`); the microwave closed: its
      angle within 0.3 rad of 0, after it was opened
    """

    paper_name = "K-MS-10"
    aliases = ("KitchenMS10", "Kitchen-MS-10")
    suite = MS_SUITE
    ordered = True
    description = ("pull the microwave door open, move the kettle forward, use the round knob to "
                   "flick the light switch, rotate the top left burner with the red tip, use "
                   "the rightmost vertical bar to slide the door, rotate the bottom right "
                   "burner, pull the hinge cabinet door open, rotate the top right burner, "
                   "rotate the bottom left burner, then push the microwave door closed.")
    reference_plan = (_MICROWAVE, _KETTLE, _LIGHT, _TOP_LEFT, _SLIDE, _BOTTOM_RIGHT, _HINGE,
                      _TOP_RIGHT, _BOTTOM_LEFT, _CLOSE_MICROWAVE)
    elements = ("microwave", "kettle", "light switch", "top left burner", "slide cabinet",
                "bottom right burner", "hinge cabinet", "top right burner",
                "bottom left burner", "close microwave")


class KitchenChainOracle(KitchenOracle):
    solves = (KitchenMS3Env, KitchenMS4Env, KitchenMS5Env, KitchenMS7Env, KitchenMS10Env)
