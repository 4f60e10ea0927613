"""
Offscreen rendering of episodes: a video (MP4 or GIF) and a PNG trajectory plot.

Frames come from MuJoCo's offscreen renderer (top camera) when an OpenGL backend is available;
MuJoCo reads ``MUJOCO_GL`` when it is first imported, so set ``MUJOCO_GL=egl`` (GPU or Mesa EGL,
works here) or ``MUJOCO_GL=osmesa`` before importing can_sim. Without any GL backend the
renderer falls back to frames drawn by matplotlib (Agg canvas) from the records: same scene, flat
shapes. ``backend='matplotlib'`` forces the fallback.

Command line (scripted reach controller)::

    MUJOCO_GL=egl python -m can_sim.render point_mass:reach+obstacle+door --out /tmp/ep
"""

import argparse
import os
from typing import Callable, Optional

from can_sim.controllers import reach_controller
from can_sim.env import BatchedEnv, make_env
from can_sim.geometry import DOOR_HALF_LENGTH
from can_sim.robots import build_model, capsules
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Rectangle
import mujoco
import numpy as np

ARENA = {'point_mass': ((-1.1, 1.1), (-1.1, 1.1)), 'articulated': ((-1.7, 1.7), (-0.4, 1.4))}
"""Plot limits (x, y) of each robot's world, m."""


class FrameRenderer:
    """Renders env ``i`` of a BatchedEnv as an (H, W, 3) uint8 image."""

    def __init__(self, env: BatchedEnv, width: int = 480, height: int = 480,
                 backend: str = 'auto'):
        self.env = env
        self.width = width
        self.height = height
        self.backend = 'matplotlib'
        self._renderer = None
        if backend not in ('auto', 'mujoco', 'matplotlib'):
            raise ValueError(f"backend must be 'auto', 'mujoco' or 'matplotlib', got {backend!r}")
        if backend != 'matplotlib':
            try:
                self._model = build_model(env.spec, env.config)
                self._data = mujoco.MjData(self._model)
                self._renderer = mujoco.Renderer(self._model, height, width)
                self.backend = 'mujoco'
            except Exception as exc:  # noqa: B902 - any GL failure means: no GL here
                if backend == 'mujoco':
                    raise RuntimeError(f'MuJoCo offscreen rendering unavailable: {exc}') from exc

    def render(self, i: int = 0) -> np.ndarray:
        """Render the current frame of env ``i``."""
        if self.backend == 'mujoco':
            return self._render_mujoco(i)
        return render_matplotlib(self.env, i, self.width, self.height)

    def _render_mujoco(self, i: int) -> np.ndarray:
        qpos, qvel, mocap = self.env.mujoco_state(i)
        self._data.qpos[:] = qpos
        self._data.qvel[:] = qvel
        self._data.mocap_pos[:] = mocap
        for attribute in self.env.attributes:
            if attribute.kind == 'obstacle':
                self._model.geom(attribute.instance).size[0] = attribute.radius[i]
        mujoco.mj_forward(self._model, self._data)
        self._renderer.update_scene(self._data, camera='top')
        return self._renderer.render().copy()

    def close(self) -> None:
        """Free the GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _draw_scene(ax, env: BatchedEnv, i: int) -> None:
    robot = env.robot_record()
    (x0, x1), (y0, y1) = ARENA[env.spec.robot]
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect('equal')
    ax.add_patch(Circle(robot.target[i], robot.target_radius[i], color='tab:green', alpha=0.4))
    for attribute in env.attributes:
        rec = env.attribute_record(attribute.instance)
        if attribute.kind == 'obstacle':
            ax.add_patch(Circle(rec.center[i], rec.radius[i], color='tab:red', alpha=0.5))
        elif attribute.kind == 'door':
            t = rec.thickness[i]
            lo, hi, wx = rec.opening_low[i], rec.opening_high[i], rec.wall_x[i]
            pieces = [(lo - 2 * DOOR_HALF_LENGTH, lo), (hi, hi + 2 * DOOR_HALF_LENGTH)]
            for y_lo, y_hi in pieces:
                ax.add_patch(Rectangle((wx - t / 2, y_lo), t, y_hi - y_lo, color='0.35'))
            if not rec.open[i]:
                ax.add_patch(Rectangle((wx - t / 2, lo), t, hi - lo, color='tab:brown'))
    a, b = capsules(env.geometry, robot.joint_positions[i:i + 1], robot.base_position[i:i + 1])
    for (pa, pb), r in zip(zip(a[0], b[0]), env.geometry.capsule_radii):
        if np.allclose(pa, pb):
            ax.add_patch(Circle(pa, r, color='tab:blue'))
        else:
            ax.plot([pa[0], pb[0]], [pa[1], pb[1]], color='tab:blue', lw=3, solid_capstyle='round')
    ax.set_title(f'{env.spec} env {i} step {robot.step[i]}', fontsize=8)


def render_matplotlib(env: BatchedEnv, i: int = 0, width: int = 480, height: int = 480
                      ) -> np.ndarray:
    """Draw the fallback frame of env ``i`` with matplotlib from the records, (H, W, 3) uint8."""
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes([0.08, 0.06, 0.9, 0.88])
    _draw_scene(ax, env, i)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def run_episode(env: BatchedEnv, policy: Optional[Callable] = None, seed: Optional[int] = 0,
                random_level: float = 1.0, renderer: Optional[FrameRenderer] = None,
                env_index: int = 0, frame_every: int = 1):
    """
    Run one episode of env ``env_index`` (all envs step); return (trajectory, frames).

    ``policy(env) -> (N, action_dim)`` defaults to the scripted reach controller. The
    trajectory is a dict of per-step arrays: end_effector, target, obstacle centres, reward.
    """
    policy = policy or (lambda e: reach_controller(e.spec.robot)(e.robot_record()))
    env.reset(seed=seed, random_level=random_level)
    i = env_index
    frames: list[np.ndarray] = []
    ee, obstacles, rewards = [env.robot_record().end_effector[i]], [], []

    def snapshot():
        obstacles.append([env.attribute_record(a.instance).center[i]
                          for a in env.attributes if a.kind == 'obstacle'])
        if renderer is not None and env.step_count[i] % frame_every == 0:
            frames.append(renderer.render(i))

    snapshot()
    for _ in range(env.config.episode_steps):
        result = env.step(policy(env))
        ee.append(env.robot_record().end_effector[i])
        rewards.append(result.reward[i])
        snapshot()
        if result.terminated[i] or result.truncated[i]:
            break
    trajectory = {'end_effector': np.array(ee), 'target': env.robot_record().target[i],
                  'obstacles': np.array(obstacles), 'reward': np.array(rewards)}
    return trajectory, frames


def save_video(frames: list[np.ndarray], path: str, fps: int = 50) -> str:
    """Write frames to ``path`` (.mp4 through imageio-ffmpeg, or .gif)."""
    import imageio.v2 as imageio
    if path.endswith('.gif'):
        imageio.mimsave(path, frames, duration=1.0 / fps, loop=0)
    else:
        imageio.mimsave(path, frames, fps=fps, macro_block_size=1)
    return path


def save_trajectory_plot(env: BatchedEnv, trajectory, path: str, env_index: int = 0,
                         title: str = '') -> str:
    """
    PNG of the end effector's path over the final scene, every element in the legend.

    ``title`` (task, modules, outcome) goes above the plot; without it the scene's own.
    """
    fig = Figure(figsize=(5.6, 6.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    _draw_scene(ax, env, env_index)
    p = trajectory['end_effector']
    handles = [
        Line2D([], [], color='tab:orange', lw=1.5, label='end-effector path'),
        Line2D([], [], marker='o', color='k', lw=0, label='start'),
        Patch(color='tab:green', alpha=0.4, label='target'),
        Line2D([], [], color='tab:blue', lw=3, label='robot (final pose)')]
    ax.plot(p[:, 0], p[:, 1], '-', color='tab:orange', lw=1.5)
    ax.plot(*p[0], 'o', color='k')
    obs = trajectory['obstacles']
    if obs.ndim == 3 and obs.shape[1]:
        for k in range(obs.shape[1]):
            ax.plot(obs[:, k, 0], obs[:, k, 1], ':', color='tab:red', lw=1)
        handles += [Patch(color='tab:red', alpha=0.5, label='obstacle (final position)'),
                    Line2D([], [], color='tab:red', ls=':', lw=1, label='obstacle path')]
    if any(a.kind == 'door' for a in env.attributes):
        handles += [Patch(color='0.35', label='wall'), Patch(color='tab:brown', label='door')]
    ax.legend(handles=handles, loc='upper right', fontsize=7, framealpha=0.8)
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    if title:
        ax.set_title(title, fontsize=8)
    fig.tight_layout()  # keeps the axis labels inside the image
    fig.savefig(path)
    return path


def label_frames(frames: list[np.ndarray], lines: Callable[[int], list[str]]) -> list[np.ndarray]:
    """Return the frames with ``lines(k)`` written on a dark band at the top of frame k."""
    from PIL import Image, ImageDraw, ImageFont
    font = ImageFont.load_default(size=12)
    out = []
    for k, frame in enumerate(frames):
        image = Image.fromarray(frame)
        draw = ImageDraw.Draw(image)
        text = lines(k)
        draw.rectangle([0, 0, image.width, 6 + 15 * len(text)], fill=(20, 20, 20))
        for row, line in enumerate(text):
            draw.text((6, 4 + 15 * row), line, fill=(255, 255, 255), font=font)
        out.append(np.asarray(image))
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description='Render one scripted episode of a CAN task.')
    parser.add_argument('task')
    parser.add_argument('--out', default='.', help='output directory')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--random-level', type=float, default=1.0)
    parser.add_argument('--backend', default='auto')
    parser.add_argument('--format', default='mp4', choices=('mp4', 'gif'))
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    env = make_env(args.task, 1)
    renderer = FrameRenderer(env, backend=args.backend)
    trajectory, frames = run_episode(env, seed=args.seed, random_level=args.random_level,
                                     renderer=renderer)
    stem = os.path.join(args.out, str(env.spec).replace(':', '_').replace('+', '-'))
    video = save_video(frames, f'{stem}.{args.format}')
    plot = save_trajectory_plot(env, trajectory, f'{stem}.png')
    renderer.close()
    print(f'{renderer.backend} backend: {len(frames)} frames -> {video}; plot -> {plot}; '
          f'return {trajectory["reward"].sum():.3f}')


if __name__ == '__main__':
    main()
