"""Rendering: exact text, the RGB picture (orientation, colours, sizes), the pygame window."""

import sys

import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

from pursuit_env import PredatorPreyEnv, PredatorPreyJointEnv
from pursuit_env import render as render_module

P0, P1 = "predator_0", "predator_1"
PREY_RGB, P0_RGB, P1_RGB = render_module.COLORS
CELL = 24


def _env(mode, **kwargs):
    env = PredatorPreyEnv(render_mode=mode, **kwargs)
    env.reset(seed=0, options={"positions": {"prey": (2, 1), P0: (0, 0), P1: (9, 9)}})
    return env


def test_ansi_exact():
    expected = (
        "0 . . . . . . . . .\n"
        ". . X . . . . . . .\n"
        ". . . . . . . . . .\n"
        ". . . . . . . . . .\n"
        ". . . . . . . . . .\n"
        ". . . . . . . . . .\n"
        ". . . . . . . . . .\n"
        ". . . . . . . . . .\n"
        ". . . . . . . . . .\n"
        ". . . . . . . . . 1\n"
    )
    assert _env("ansi").render() == expected


def test_ansi_small_grid_after_a_move():
    env = PredatorPreyEnv(grid_size=3, render_mode="ansi", prey_stay_probability=1.0)
    env.reset(options={"positions": {"prey": (1, 1), P0: (0, 0), P1: (2, 0)}})
    assert env.render() == "0 . 1\n. X .\n. . .\n"
    env.step({P0: 2, P1: 4})  # predator_0 down to (0, 1); predator_1 right, wrapping to (0, 0)
    assert env.render() == "1 . .\n0 X .\n. . .\n"


def _cell_pixel(xy):
    return xy[1] * CELL + CELL // 2, xy[0] * CELL + CELL // 2  # (row, column)


def test_rgb_array():
    frame = _env("rgb_array").render()
    assert frame.shape == (240, 240, 3) and frame.dtype == np.uint8
    for xy, color in (((2, 1), PREY_RGB), ((0, 0), P0_RGB), ((9, 9), P1_RGB)):
        assert tuple(frame[_cell_pixel(xy)]) == color
        # One 16x16 block of each colour (a 4-pixel margin inside the 24-pixel cell), in that cell.
        mask = np.all(frame == color, axis=-1)
        rows, cols = np.nonzero(mask)
        assert mask.sum() == 16 * 16
        assert (rows // CELL == xy[1]).all() and (cols // CELL == xy[0]).all()
    # Not transposed: the cell (x=1, y=2) is empty.
    assert tuple(frame[_cell_pixel((1, 2))]) == render_module.BACKGROUND


def test_rgb_array_scales_with_the_grid_and_returns_fresh_arrays():
    env = _env("rgb_array", grid_size=10)
    a, b = env.render(), env.render()
    assert a is not b
    a[:] = 0
    assert tuple(env.render()[_cell_pixel((2, 1))]) == PREY_RGB
    small = PredatorPreyEnv(grid_size=5, render_mode="rgb_array")
    small.reset(seed=0)
    assert small.render().shape == (120, 120, 3)


def test_no_render_mode_renders_nothing():
    env = _env(None)
    assert env.render() is None


def test_joint_env_renders_its_game():
    env = PredatorPreyJointEnv(render_mode="ansi")
    env.reset(seed=0, options={"positions": {"prey": (2, 1), P0: (0, 0), P1: (9, 9)}})
    assert env.render() == _env("ansi").render()
    assert env.render_mode == "ansi"


def test_human_mode(monkeypatch):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = PredatorPreyEnv(render_mode="human", prey_stay_probability=1.0)
    env.metadata = {**env.metadata, "render_fps": 1000}  # this instance only: do not sleep 1/4 s a frame
    try:
        env.reset(seed=0, options={"positions": {"prey": (2, 1), P0: (0, 0), P1: (9, 9)}})  # draws
        assert env._window is not None
        env.step({P0: 4, P1: 0})  # draws again
        assert env.render() is None
        # The window shows the rgb_array picture, the right way round.
        shown = np.transpose(pygame.surfarray.array3d(pygame.display.get_surface()), (1, 0, 2))
        np.testing.assert_array_equal(shown, render_module.rgb_array(env._cells, env.grid_size))
    finally:
        env.close()
    assert env._window is None
    env.close()  # closing twice is harmless


def test_closing_one_human_env_leaves_another_drawing_and_a_copy_opens_its_own(monkeypatch):
    """pygame has one display a process: it is quit when the last window closes, not the first."""
    import copy
    import pickle

    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    first, second = (PredatorPreyEnv(render_mode="human", prey_stay_probability=1.0) for _ in range(2))
    for env in (first, second):
        env.metadata = {**env.metadata, "render_fps": 1000}
    try:
        first.reset(seed=0)
        second.reset(seed=1, options={"positions": {"prey": (2, 1), P0: (0, 0), P1: (9, 9)}})
        twin = copy.deepcopy(second)  # drops the window (it holds the pygame module)
        assert twin._window is None and pickle.loads(pickle.dumps(second))._window is None
        first.close()
        second.step({P0: 4, P1: 0})  # draws: the display is still open
        shown = np.transpose(pygame.surfarray.array3d(pygame.display.get_surface()), (1, 0, 2))
        np.testing.assert_array_equal(shown, render_module.rgb_array(second._cells, second.grid_size))
        twin.step({P0: 4, P1: 0})
        assert twin._window is not None and twin._cells == second._cells
    finally:
        for env in (first, second, twin):
            env.close()
    assert render_module.HumanWindow._open == 0 and not pygame.display.get_init()


def test_human_mode_without_pygame(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # import pygame -> ImportError
    env = PredatorPreyEnv(render_mode="human")  # constructible, as PettingZoo's render_test needs
    with pytest.raises(DependencyNotInstalled, match=r'pip install "sparse-pursuit\[human\]"') as info:
        env.reset(seed=0)  # before anything changes
    assert "pygame" in str(info.value)
    assert isinstance(info.value.__cause__, ImportError)
    assert env.agents == [] and env._cells is None
