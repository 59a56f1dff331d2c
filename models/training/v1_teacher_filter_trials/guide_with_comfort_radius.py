import sys, numpy as np
from conav_drake.control.world_adapter import behind_safety_layer
from conav_drake.world.config import scenario_config
from conav_drake.world.world import CoNavWorld
from conav_drake.world import policies as P
from conav_drake.evaluate import run_episodes, summarize

pad = float(sys.argv[1]); layer = sys.argv[2] == "1"
class ComfortGuide(P.GuidePolicy):
    def __call__(self, observation):
        w = self.world
        saved = w.human_radius.copy()
        w.human_radius[:] = saved + pad
        try:
            return super().__call__(observation)
        finally:
            w.human_radius[:] = saved
sc = scenario_config("circle_crossing", humans=10, crowd_reacts=True)
world = CoNavWorld(sc, 50, seed=0)
pol = ComfortGuide(world)
if layer: pol = behind_safety_layer(pol, world, sc)
s = summarize(run_episodes(world, pol, 100))
m = s["metrics"]; print(pad, layer, {k: round(m[k], 3) for k in ("success", "collision_dynamic", "contact_loss", "timeout", "nav_time_s")})
