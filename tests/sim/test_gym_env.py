"""The optional gymnasium wrapper (skipped when gymnasium is not installed)."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from imitgp.sim.gym_env import SimEnv, register


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_env_passes_gymnasium_checker():
    from gymnasium.utils.env_checker import check_env

    env = SimEnv("bookshelves-1", size=(64, 32))
    check_env(env, skip_render_check=True)


def test_reset_step_and_goal_progress_reward():
    env = SimEnv("corridor", course="c07", size=(64, 32), render_mode="rgb_array")
    obs, _ = env.reset(seed=1)
    assert obs["image"].shape == (32, 64) and obs["target"][0] > 600
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, _ = env.step(np.array([0.5, 0.0], np.float32))
    assert reward > 0.0 and not terminated and not truncated
    assert env.render().shape == (32, 64, 3)


def test_registered_make():
    register()
    env = gymnasium.make("imitgp/Sim-v0", world="bookshelves-1", size=(32, 16))
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (16, 32)
