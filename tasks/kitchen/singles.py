"""The paper's five single-stage Kitchen tasks: one element of the shared kitchen each.

A single task's labels are the paper's (Appendix F's objects for it), not the whole kitchen's:
they are what its planner prompt lists and what a plan may name."""

from __future__ import annotations

from ..base import register
from .scene import KitchenEnv, KitchenOracle


@register("KitchenMicrowave-v1", max_episode_steps=200)
class KitchenMicrowaveEnv(KitchenEnv):
    """**Task Description:**
    D4RL kitchen's microwave: pull the microwave door open by its handle, a vertical bar on
    the door's right edge; the door hangs on a vertical hinge at its left edge and swings
    towards the robot (negative angles).

    **Randomizations:**
    - the robot's initial joints (ManiSkill's table scene), the kettle's spot within ±1 cm and
      its yaw within ±0.2 rad; every joint starts at 0 (D4RL's kitchen varies only small
      noise on its initial state)

    **Success Conditions:**
    - the door's angle within 0.3 rad of D4RL's goal, -0.75 rad (D4RL's `BONUS_THRESH`)
    """

    paper_name = "K-Microwave"
    aliases = ("Kitchen-Microwave",)
    description = "pull the microwave door open."
    reference_plan = (("microwave door handle", "open"),)
    labels = ("microwave door handle", "microwave")
    paper_reply = "[(“microwave door handle”, “open”)]"
    elements = ("microwave",)


@register("KitchenSlide-v1", max_episode_steps=200)
class KitchenSlideEnv(KitchenEnv):
    """**Task Description:**
    D4RL kitchen's slide cabinet: the sliding door of the wall cabinet on the right, held by
    the vertical bar at its right edge (the rightmost of the kitchen's vertical bars), slid
    left along its rail.

    **Randomizations:**
    - as every kitchen task: the robot's initial joints, the kettle within ±1 cm / ±0.2 rad

    **Success Conditions:**
    - the door's travel within 0.15 m of 0.185 m: D4RL's 0.37 m goal and 0.3 tolerance on a
      slide scaled by 0.5 (see `tasks.kitchen.scene`)
    """

    paper_name = "K-Slide"
    aliases = ("Kitchen-Slide",)
    description = "use the rightmost vertical bar to slide the door."
    reference_plan = (("rightmost vertical bar", "open"),)
    labels = ("rightmost vertical bar", "slide cabinet")
    paper_reply = "[(“rightmost vertical bar”, “open”)]"
    elements = ("slide cabinet",)


@register("KitchenLight-v1", max_episode_steps=200)
class KitchenLightEnv(KitchenEnv):
    """**Task Description:**
    D4RL kitchen's light switch: a lever with a round knob at its tip, on a vertical pivot
    at the right end of the knob strip; flick it left (negative angles) by its knob.

    **Randomizations:**
    - as every kitchen task: the robot's initial joints, the kettle within ±1 cm / ±0.2 rad

    **Success Conditions:**
    - the lever's angle within 0.3 rad of D4RL's goal, -0.69 rad (its range ends at -0.7)
    """

    paper_name = "K-Light"
    aliases = ("Kitchen-Light",)
    description = "use the round knob to flick the light switch."
    reference_plan = (("knob", "turn"),)
    labels = ("knob", "light switch")
    paper_reply = "[(“knob”, “turn”)]"
    elements = ("light switch",)


@register("KitchenBurner-v1", max_episode_steps=200)
class KitchenBurnerEnv(KitchenEnv):
    """**Task Description:**
    D4RL kitchen's top burner: turn the knob of the top-left (back-left) burner, the knob
    with the red tip on its bar, clockwise seen from above (negative angles).

    **Randomizations:**
    - as every kitchen task: the robot's initial joints, the kettle within ±1 cm / ±0.2 rad

    **Success Conditions:**
    - the knob's angle within 0.3 rad of D4RL's top-burner goal, -0.92 rad
    """

    paper_name = "K-Burner"
    aliases = ("Kitchen-Burner",)
    description = "rotate the top left burner with the red tip."
    reference_plan = (("top left burner with the red tip", "turn"),)
    labels = ("top left burner with the red tip",)
    paper_reply = "[(“top left burner with the red tip”, “turn”)]"
    elements = ("top left burner",)


@register("KitchenKettle-v1", max_episode_steps=200)
class KitchenKettleEnv(KitchenEnv):
    """**Task Description:**
    D4RL kitchen's kettle: it stands on the bottom-left (front) burner; move it forward, away
    from the robot, onto the top-left (back) burner.

    **Randomizations:**
    - as every kitchen task: the robot's initial joints; the kettle's spot within ±1 cm of
      the front burner's centre and its yaw within ±0.2 rad

    **Success Conditions:**
    - the kettle stands on the back-left burner: its centre within 5 cm of the burner's in
      xy, resting on the stove and let go (D4RL's 7-D pose test does not scale; see
      `tasks.kitchen.scene`)
    """

    paper_name = "K-Kettle"
    aliases = ("Kitchen-Kettle",)
    description = "move the kettle forward."
    reference_plan = (("kettle", "push"),)
    labels = ("kettle",)
    paper_reply = "[(“kettle”, “push”)]"
    elements = ("kettle",)


class KitchenSingleOracle(KitchenOracle):
    solves = (KitchenMicrowaveEnv, KitchenSlideEnv, KitchenLightEnv, KitchenBurnerEnv,
              KitchenKettleEnv)
