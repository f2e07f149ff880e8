"""Rendering of a configuration: text, an RGB array (numpy only) and a pygame window."""

import importlib.util

import numpy as np
from gymnasium.error import DependencyNotInstalled

RENDER_MODES = ("ansi", "rgb_array", "human")  # every mode the env knows; "human" needs pygame
CELL_PIXELS = 24
BACKGROUND = (235, 235, 235)
GRID_LINES = (200, 200, 200)
# prey, predator_0, predator_1
COLORS = ((200, 40, 40), (40, 80, 200), (40, 160, 70))
SYMBOLS = ("X", "0", "1")
# predator_2, predator_3, ...: these colours in turn, and the symbols 2-9, a-z, A-Z, then "#".
MORE_COLORS = ((230, 150, 30), (140, 60, 170), (30, 160, 170), (200, 80, 150), (120, 110, 40), (90, 90, 90))
MORE_SYMBOLS = "23456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"


def entity_colors(n_entities):
    """RGB colour of each entity of a configuration: the prey's, then each predator's."""
    return [COLORS[k] if k < len(COLORS) else MORE_COLORS[(k - len(COLORS)) % len(MORE_COLORS)]
            for k in range(n_entities)]


def entity_symbols(n_entities):
    """Text symbol of each entity: ``X`` the prey, then ``0``, ``1``, ... for the predators."""
    return [SYMBOLS[k] if k < len(SYMBOLS) else (MORE_SYMBOLS + "#" * n_entities)[k - len(SYMBOLS)]
            for k in range(n_entities)]


def ansi(cells, grid_size):
    """Text picture: one line per row (row 0 first), ``X`` prey, ``0``, ``1``, ... predators
    (:func:`entity_symbols`; drawn in agent order, after the prey), ``.`` empty."""
    board = [["."] * grid_size for _ in range(grid_size)]
    for cell, symbol in zip(cells, entity_symbols(len(cells))):
        board[cell // grid_size][cell % grid_size] = symbol
    return "\n".join(" ".join(row) for row in board) + "\n"


def rgb_array(cells, grid_size):
    """uint8 image of shape ``(grid_size * 24, grid_size * 24, 3)``; row 0 on top; one square of
    each entity's :func:`entity_colors`, drawn in agent order after the prey."""
    size = grid_size * CELL_PIXELS
    image = np.empty((size, size, 3), dtype=np.uint8)
    image[:] = BACKGROUND
    image[::CELL_PIXELS, :] = GRID_LINES
    image[:, ::CELL_PIXELS] = GRID_LINES
    margin = CELL_PIXELS // 6
    for cell, color in zip(cells, entity_colors(len(cells))):
        top = (cell // grid_size) * CELL_PIXELS + margin
        left = (cell % grid_size) * CELL_PIXELS + margin
        image[top : top + CELL_PIXELS - 2 * margin, left : left + CELL_PIXELS - 2 * margin] = color
    return image


def pygame_installed():
    """Whether ``import pygame`` would find a module (without importing it)."""
    try:
        return importlib.util.find_spec("pygame") is not None
    except (ImportError, ValueError):  # ValueError: a None entry in sys.modules (import blocked)
        return False


def require_pygame():
    """The pygame module, imported on first use (the optional ``human`` extra)."""
    try:
        import pygame
    except ImportError as error:
        raise DependencyNotInstalled(
            'render_mode="human" needs pygame: pip install "sparse-pursuit[human]" (or pip install pygame-ce)'
        ) from error
    return pygame


class HumanWindow:
    """A pygame window showing :func:`rgb_array` frames. pygame has one display a process, so
    the windows of a process share it (each frame drawn whole); it is closed, and pygame quit,
    when the last of them closes."""

    _open = 0  # windows of this process not yet closed

    def __init__(self, grid_size, fps):
        pygame = require_pygame()
        self._pygame = pygame
        pygame.init()
        HumanWindow._open += 1
        size = grid_size * CELL_PIXELS
        self._screen = pygame.display.set_mode((size, size))
        pygame.display.set_caption("predator_prey_v0")
        self._clock = pygame.time.Clock()
        self._fps = fps

    def draw(self, frame):
        pygame = self._pygame
        pygame.event.pump()
        surface = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._screen.blit(surface, (0, 0))
        pygame.display.flip()
        self._clock.tick(self._fps)

    def close(self):
        HumanWindow._open -= 1
        if HumanWindow._open == 0:  # pygame.quit would close the display of the windows still open
            self._pygame.display.quit()
            self._pygame.quit()
