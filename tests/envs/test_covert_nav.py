"""encomp/CovertNav-v0: gymnasium's checker, reproducible resets, episode ends, bad actions."""
import subprocess
import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the 'gym' extra (gymnasium==1.0.0) is not installed")

from encomp.envs import ENV_ID  # noqa: E402
from encomp.envs.covert_nav import CovertNavConfig, CovertNavEnv  # noqa: E402
from encomp.errors import ConfigError, InputError  # noqa: E402

FAST = dict(lidar_azimuths=360)  # a coarser LiDAR keeps the tests quick; the default is 900

TINY = """
name = "tiny"
seed = 1
time_limit_s = 60.0
[world]
bounds_m = [0.0, 0.0, 40.0, 40.0]
[world.terrain]
kind = "flat"
[robot]
start = [5.0, 20.0, 0.0]
goal = [{goal_x}, 20.0]
goal_tolerance_m = 1.0
[[threats]]
position = [38.0, 38.0]
range_m = 3.0
fov_deg = 360.0
detection_time_s = 3.0
[[objects]]
kind = "wall"
center = [{wall_x}, 20.0]
size = [0.4, 12.0, 2.4]
"""


def tiny(tmp_path, goal_x, wall_x):
    p = tmp_path / f"tiny_{goal_x}_{wall_x}.toml"
    p.write_text(TINY.format(goal_x=goal_x, wall_x=wall_x))
    return str(p)


def run_straight(env, v=1.0, n=60):
    for _ in range(n):
        obs, r, term, trunc, info = env.step(np.array([v, 0.0], np.float32))
        if term or trunc:
            return r, term, trunc, info
    raise AssertionError("episode did not end")


def test_passes_gymnasiums_env_checker():
    from gymnasium.utils.env_checker import check_env

    env = CovertNavEnv(render_mode="rgb_array", **FAST)
    check_env(env, skip_render_check=False)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["maps"].shape == (4, 32, 32)  # cover, threat, height, goal map
    img = env.render()
    assert img.dtype == np.uint8 and img.shape == (240, 240, 3)
    assert (img == np.array([20, 40, 160], np.uint8)).all(-1).any()  # the robot is drawn


def test_make_by_module_qualified_id_and_import_encomp_does_not_import_gymnasium():
    code = ("import sys, encomp; assert 'gymnasium' not in sys.modules, 'imported too early'; "
            "import gymnasium; env = gymnasium.make('encomp.envs:encomp/CovertNav-v0', lidar_azimuths=90, "
            "time_limit_s=1.0); o, _ = env.reset(seed=1); assert o['maps'].shape == (4, 32, 32); print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr[-2000:]
    assert ENV_ID in gym.registry


def test_import_encomp_works_without_gymnasium():
    code = ("import sys; sys.modules['gymnasium'] = None; import encomp\n"
            "try:\n    import encomp.envs\nexcept ImportError as e:\n    print('needs', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "encomp-nav[gym]" in out.stdout, out.stderr[-2000:]


def test_reset_seed_is_reproducible():
    env = CovertNavEnv(**FAST)
    a, _ = env.reset(seed=7)
    steps_a = [env.step([1.0, 0.3]) for _ in range(3)]
    b, _ = env.reset(seed=7)
    steps_b = [env.step([1.0, 0.3]) for _ in range(3)]
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    for sa, sb in zip(steps_a, steps_b):
        for k in sa[0]:
            np.testing.assert_array_equal(sa[0][k], sb[0][k])
        assert sa[1:4] == sb[1:4]
    c, _ = env.reset(seed=8)  # another seed: other sensor noise, other maps
    assert not np.array_equal(a["maps"], c["maps"])


def test_truncated_at_the_time_limit_not_terminated():
    env = CovertNavEnv(time_limit_s=2.0, **FAST)
    env.reset(seed=0)
    _, _, term, trunc, info = env.step([0.0, 0.0])
    assert not term and not trunc
    _, _, term, trunc, info = env.step([0.0, 0.0])
    assert trunc and not term and info["t_s"] == pytest.approx(2.0)
    with pytest.raises(InputError, match="reset"):
        env.step([0.0, 0.0])
    env.reset()
    env.step([0.0, 0.0])  # a new episode


def test_terminated_on_goal_collision_and_detection(tmp_path):
    env = CovertNavEnv(scenario=tiny(tmp_path, goal_x=11.0, wall_x=30.0), **FAST)
    env.reset(seed=0)
    r, term, trunc, info = run_straight(env)
    assert term and not trunc and info["goal_reached"] and not info["collided"]
    assert info["reward_terms"]["goal"] > 0

    env = CovertNavEnv(scenario=tiny(tmp_path, goal_x=35.0, wall_x=10.0), **FAST)
    env.reset(seed=0)
    r, term, trunc, info = run_straight(env)
    assert term and not trunc and info["collided"] and not info["goal_reached"]
    assert info["reward_terms"]["collision"] == -env.config.rewards.lambda_collision and r < 0

    env = CovertNavEnv(**FAST)  # urban: straight across the plaza in the observers' sight
    env.reset(seed=3)
    r, term, trunc, info = run_straight(env, n=40)
    assert term and not trunc and info["detected"] and not info["collided"]


def test_out_of_box_actions_are_clipped_and_bad_ones_raise():
    env = CovertNavEnv(**FAST)
    with pytest.raises(InputError, match="reset"):
        env.step([1.0, 0.0])
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([5.0, -3.0]))
    assert info["action_clipped"]
    assert env.sim.omega >= -env.config.action_space.omega_max_radps - 1e-9
    _, _, _, _, info = env.step([1.0, 0.0])
    assert not info["action_clipped"]
    with pytest.raises(InputError, match="action"):
        env.step([np.nan, 0.0])
    with pytest.raises(InputError, match="action"):
        env.step([1.0, 0.0, 2.0])


def test_bad_config_is_a_typed_error():
    with pytest.raises(ConfigError, match="action_period_s"):
        CovertNavConfig(action_period_s=0.0)
    with pytest.raises(ConfigError, match="procedural"):
        CovertNavConfig(procedural="moon")
    with pytest.raises(ConfigError, match="multiple"):
        CovertNavEnv(action_period_s=0.25)
    with pytest.raises(ConfigError, match="render_mode"):
        CovertNavEnv(render_mode="human")


def test_procedural_worlds_change_with_the_seed():
    env = CovertNavEnv(procedural="forest", time_limit_s=1.0, **FAST)
    env.reset(seed=0)
    first = env.scenario
    env.reset(seed=0)
    assert env.scenario == first
    env.reset(seed=1)
    assert env.scenario != first
