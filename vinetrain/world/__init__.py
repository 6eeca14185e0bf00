"""A procedural RGB-D vineyard: row geometry, site appearance, a ground-robot camera and a renderer.

world = make_world("grugliasco", seed=1)
rgb, depth, mask = render(world, world.layout.pose_on_midline(a=5.0), size=(224, 224))
field = make_world("grugliasco", seed=1, realism="field")  # what footage has: see docs/synthetic.md
"""

from vinetrain.world.appearance import PRESETS, Appearance, site_appearance
from vinetrain.world.camera import Camera, Motion, Pose
from vinetrain.world.geometry import Layout
from vinetrain.world.render import render
from vinetrain.world.world import World, make_world

__all__ = [
    "PRESETS", "Appearance", "Camera", "Layout", "Motion", "Pose", "World", "make_world", "render", "site_appearance",
]
