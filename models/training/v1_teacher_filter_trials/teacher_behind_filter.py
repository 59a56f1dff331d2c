import sys
from conav_drake.control.safety_filter import SafetyFilterConfig
from conav_drake.control.world_adapter import FilterLayer, SafetyStack
from conav_drake.world.config import scenario_config
from conav_drake.world.world import CoNavWorld
from conav_drake.world.policies import make_policy
from conav_drake.evaluate import run_episodes, summarize
name, humans, filt = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "osqp"
sc = scenario_config("circle_crossing", humans=humans, crowd_reacts=True)
world = CoNavWorld(sc, 50, seed=0)
pol = make_policy(name, world)
if filt:
    pol = SafetyStack(pol, FilterLayer(world, SafetyFilterConfig(obstacle_margin_m=0.35)))
m = summarize(run_episodes(world, pol, 200))["metrics"]
print(name, humans, sys.argv[3], " / ".join(f"{100*m[k]:.1f}" for k in ("success", "collision_dynamic", "contact_loss", "timeout")), f"{m['nav_time_s']:.1f} s", flush=True)
