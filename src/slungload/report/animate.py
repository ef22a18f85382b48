"""See the formation fly: a 3-D animation of a saved run or a Result.

Each frame shows every vehicle as a small body (its arms out to the rotor hubs and its body
axes x red, y green, z blue, turned by the recorded body->NED quaternion), the cables from
the hook points to the load coloured by tension (dashed grey when slack), the load with its
trail and ground shadow, the reference point P_r and its path, and the waypoints. The view
is east to the right, north into the page, up up (NED turned to a right-handed east-north-up
view: ``(x_E, y_E, z_E) -> (y_E, x_E, -z_E)``, :func:`ned_to_view`).

- :func:`write_video` writes MP4 (H.264 through imageio-ffmpeg's bundled ffmpeg) or GIF,
  drawn with matplotlib, by the file's suffix.
- :func:`write_html` writes an interactive viewer (plotly, its JavaScript embedded so it
  works offline), frames with a slider and play/pause; :func:`viewer_html` returns the same
  viewer as an HTML snippet for report pages.
- :func:`frame_geometry` is what both draw: tested against the recorded states.

Frames are taken at ``fps`` over ``duration`` seconds of playback (default: real time) from
the recorded samples nearest in time: a 60 s run at 200 Hz becomes 1200 video frames at 20
fps, 600 viewer frames at 10 fps. A failed or early-ended run says so in every frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slungload.report.runplots import RunData, as_run, robust_limits, view_points, waypoints

VIDEO_SUFFIXES = (".mp4", ".gif")
HTML_SUFFIXES = (".html", ".htm")
# Vehicles in colours that are none of the body axes' red, green, blue.
VEHICLE_COLORS = ("#7b3294", "#e66101", "#8c564b", "#e7298a", "#666666", "#b8860b")
AXIS_COLORS = ("#e41a1c", "#33a02c", "#1f5fd0")  # body x, y, z
HTML_TRAIL_POINTS = 25  # per frame: the trail dominates a viewer frame's size
DEFAULT_ARM_RADIUS = 0.98  # [m] hub distance of the shipped octarotor (0.69 m STA and BL)


class AnimationError(ValueError):
    """An animation request was refused: ``field`` names the option, ``value`` what was given."""

    def __init__(self, field_name: str, value, reason: str):
        self.field = field_name
        self.value = value
        self.reason = reason
        super().__init__(f"{field_name} = {value!r}: {reason}")


# --------------------------------------------------------------------------- geometry
def ned_to_view(p) -> np.ndarray:
    """NED [north, east, down] -> view [east, north, up], shape (..., 3)."""
    p = np.asarray(p, dtype=float)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


def quat_to_dcm(q) -> np.ndarray:
    """Rotation matrix R (body -> NED) of Hamilton quaternions (w, x, y, z), shape (..., 3, 3).

    Normalises q first (recorded quaternions carry integration round-off)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = (q[..., k] for k in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def frame_indices(t, fps: float, duration: float | None = None, t_start: float | None = None,
                  t_end: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices and their times for an animation of ``duration`` s at ``fps``.

    ``duration`` None: real time (t_end - t_start). Frame k shows the recorded sample
    nearest to t_start + k (t_end - t_start)/(n - 1), n = max(2, round(duration fps) + 1);
    repeats are kept when frames outnumber samples (slow motion).
    """
    t = np.asarray(t, dtype=float)
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise AnimationError("fps", fps, "must be a positive number of frames per second")
    t0 = float(t[0]) if t_start is None else float(t_start)
    t1 = float(t[-1]) if t_end is None else float(t_end)
    if not (t[0] - 1e-9 <= t0 < t1 <= t[-1] + 1e-9):
        raise AnimationError("time window", (t0, t1),
                             f"must satisfy {t[0]:g} <= start < end <= {t[-1]:g} s (the recorded span)")
    if duration is None:
        duration = t1 - t0
    if not (math.isfinite(duration) and duration > 0):
        raise AnimationError("duration", duration, "must be a positive number of seconds")
    n = max(2, int(round(duration * fps)) + 1)
    times = np.linspace(t0, t1, n)
    idx = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    idx = np.where(np.abs(t[idx - 1] - times) <= np.abs(t[idx] - times), idx - 1, idx)
    return idx, t[idx]


@dataclass(frozen=True)
class FrameGeometry:
    """What one frame draws, in view coordinates [m] (east, north, up).

    Attributes
    ----------
    t : float  [s]
    centers : ndarray, shape (nv, 3)  vehicle CoGs
    axes : ndarray, shape (nv, 3, 3)  tips of body axes x, y, z: centers + L R e_k (None: no attitude)
    arms : ndarray, shape (nv, n_arms, 3)  arm tips (rotor hubs, scaled), None without attitude
    cables : ndarray, shape (nv, 2, 3)  hook point -> load
    tension : ndarray, shape (nv,)  [N]
    load : ndarray, shape (3,)
    trail : ndarray, shape (k, 3)  the load's recent path, oldest first, ending at ``load``
    ref : ndarray, shape (3,)  reference point P_r
    """

    t: float
    centers: np.ndarray
    axes: np.ndarray | None
    arms: np.ndarray | None
    cables: np.ndarray
    tension: np.ndarray
    load: np.ndarray
    trail: np.ndarray
    ref: np.ndarray


class FormationScene:
    """Fixed quantities of an animation (view box, body size, tension colour scale) and
    :meth:`geometry` for any sample.

    Parameters
    ----------
    run : Result, DataFrame, RunData or path
    body_scale : float or None  drawn body size / true size; None: true size, enlarged so
        an arm is at least 6 % of the view's span
    trail : float  [s]  length of the load's trail
    """

    def __init__(self, run, body_scale: float | None = None, trail: float = 5.0):
        self.run: RunData = as_run(run)
        r = self.run
        self.t = r.t
        self.r_vehicles = r.r_vehicles
        self.r_load = r.r_load
        self.r_ref = r.r_ref
        self.tension_all = r.tension
        self.quat = r.quat
        self.n_vehicles = r.n_vehicles
        if not (math.isfinite(trail) and trail >= 0):
            raise AnimationError("trail", trail, "must be a non-negative number of seconds")
        self.trail_s = float(trail)
        sc = r.scenario
        arms_b, hook_b = None, np.zeros(3)
        if sc is not None:
            try:
                hubs = np.asarray(sc.rotor_layout.positions_b(sc.vehicle.cg), dtype=float)
                hubs[:, 2] = 0.0  # coaxial pairs share an arm; draw the arms in the rotor plane
                arms_b = np.unique(np.round(hubs, 9), axis=0)
                hook_b = np.asarray(sc.vehicle.hook_b, dtype=float)
            except Exception:  # a scenario without a rotor layout: the default body
                arms_b = None
        if arms_b is None:
            c = DEFAULT_ARM_RADIUS / math.sqrt(2.0)
            arms_b = np.array([[c, c, 0.0], [-c, c, 0.0], [-c, -c, 0.0], [c, -c, 0.0]])
        self.hook_b = hook_b
        # view box: all bodies, the reference, the ground; robust so a divergence does not set it
        pts, basis = (ned_to_view(p) for p in view_points(r))
        lo, hi = np.zeros(3), np.zeros(3)
        for k in range(3):
            (a, b), _ = robust_limits(pts[:, k], pad=0.0, basis=basis[:, k], clip=r.status == "failed")
            lo[k], hi[k] = a, b
        arm = float(np.max(np.linalg.norm(arms_b, axis=1)))
        lo -= 1.5 * arm
        hi += 1.5 * arm
        lo[2] = min(0.0, lo[2])  # show the ground (up = 0)
        span = float(np.max(hi - lo))
        self.lo, self.hi = lo, hi
        if body_scale is None:
            body_scale = max(1.0, 0.06 * span / arm)
        if not (math.isfinite(body_scale) and body_scale > 0):
            raise AnimationError("body_scale", body_scale, "must be a positive number")
        self.body_scale = float(body_scale)
        self.arms_b = arms_b * self.body_scale
        self.axis_length = 1.3 * arm * self.body_scale
        tens = self.tension_all[np.isfinite(self.tension_all)]
        if tens.size:
            lo_t, hi_t = np.percentile(tens, [1.0, 99.0])
        else:
            lo_t, hi_t = 0.0, 1.0
        if hi_t - lo_t < 1e-6 * max(1.0, abs(hi_t)):
            lo_t, hi_t = lo_t - 1.0, hi_t + 1.0
        self.tension_range = (float(lo_t), float(hi_t))

    def geometry(self, k: int, trail_points: int = 100) -> FrameGeometry:
        """The drawing of sample ``k``; the trail thinned to about ``trail_points`` points."""
        r_i = self.r_vehicles[k]
        centers = ned_to_view(r_i)
        if self.quat is not None:
            R = quat_to_dcm(self.quat[k])  # (nv, 3, 3) body -> NED
            axes_ned = r_i[:, None, :] + self.axis_length * np.swapaxes(R, -1, -2)  # rows: R e_k
            arms_ned = r_i[:, None, :] + np.einsum("vij,aj->vai", R, self.arms_b)
            hooks = r_i + np.einsum("vij,j->vi", R, self.hook_b)
            axes, arms = ned_to_view(axes_ned), ned_to_view(arms_ned)
        else:
            axes = arms = None
            hooks = r_i
        load = self.r_load[k]
        cables = ned_to_view(np.stack([hooks, np.broadcast_to(load, hooks.shape)], axis=1))
        t = self.t
        k0 = int(np.searchsorted(t, t[k] - self.trail_s))
        step = max(1, (k - k0) // max(1, trail_points))
        trail_idx = np.unique(np.concatenate([np.arange(k0, k + 1, step), [k]]))
        return FrameGeometry(t=float(t[k]), centers=centers, axes=axes, arms=arms, cables=cables,
                             tension=np.asarray(self.tension_all[k], dtype=float), load=ned_to_view(load),
                             trail=ned_to_view(self.r_load[trail_idx]), ref=ned_to_view(self.r_ref[k]))

    def tension_color(self, tension: float, cmap=None):
        """RGBA of a tension on the run's colour scale (1st-99th percentile of all tensions)."""
        from matplotlib import colormaps

        cmap = cmap or colormaps["viridis"]
        lo, hi = self.tension_range
        return cmap(float(np.clip((tension - lo) / (hi - lo), 0.0, 1.0)) if math.isfinite(tension) else 0.0)

    def title(self) -> str:
        return self.run.label()

    def status(self) -> str:
        return self.run.status_line()

    def waypoints(self) -> np.ndarray | None:
        """The scenario's waypoints in view coordinates, or None."""
        w = waypoints(self.run)
        return None if w is None else ned_to_view(w)


def _slack(tension: float) -> bool:
    return not (math.isfinite(tension) and tension > 0.0)


# --------------------------------------------------------------------------- video (matplotlib)
class _VideoPainter:
    """One matplotlib figure whose artists are moved frame by frame (no re-creation)."""

    def __init__(self, scene: FormationScene, size=(1280, 720), elev: float = 22.0, azim: float = -60.0):
        from matplotlib import colormaps
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize
        from matplotlib.figure import Figure

        self.scene = scene
        dpi = 100
        w, h = size
        self.fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes([-0.02, 0.035, 0.9, 0.9], projection="3d")
        self.ax = ax
        lo, hi = scene.lo, scene.hi
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(hi - lo), zoom=1.0)
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_zlabel("up [m]")
        self.cmap = colormaps["viridis"]
        # static: reference path, waypoints, ground grid
        ref = ned_to_view(scene.r_ref)
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color="0.2", ls="--", lw=0.8, alpha=0.6)
        wps = scene.waypoints()
        if wps is not None:
            ax.plot(wps[:, 0], wps[:, 1], wps[:, 2], "s", mfc="none", mec="tab:green", ms=6)
        nv = scene.n_vehicles
        self.arm_lines = []
        self.axis_lines = []
        self.center_pts = []
        for i in range(nv):
            c = VEHICLE_COLORS[i % len(VEHICLE_COLORS)]
            self.arm_lines.append([ax.plot([], [], [], color=c, lw=2.2, solid_capstyle="round")[0]
                                   for _ in range(len(scene.arms_b))])
            self.axis_lines.append([ax.plot([], [], [], color=AXIS_COLORS[a], lw=1.6)[0] for a in range(3)])
            self.center_pts.append(ax.plot([], [], [], "o", color=c, ms=5)[0])
        self.cable_lines = [ax.plot([], [], [], lw=2.4)[0] for _ in range(nv)]
        self.trail_line = ax.plot([], [], [], color="0.35", lw=1.0)[0]
        self.shadow_line = ax.plot([], [], [], color="0.6", lw=0.8, alpha=0.7)[0]
        self.shadow_pts = ax.plot([], [], [], "o", color="0.6", ms=3, alpha=0.7)[0]
        self.load_pt = ax.plot([], [], [], "o", color="black", ms=8)[0]
        self.ref_pt = ax.plot([], [], [], "X", color="tab:red", ms=8)[0]
        sm = ScalarMappable(norm=Normalize(*scene.tension_range), cmap=self.cmap)
        cax = self.fig.add_axes([0.91, 0.12, 0.015, 0.5])
        self.fig.colorbar(sm, cax=cax, label="cable tension [N]")
        failed = scene.run.status == "failed"
        self.fig.text(0.01, 0.985, scene.title(), fontsize=11, va="top")
        self.fig.text(0.01, 0.95, scene.status(), fontsize=10, va="top",
                      color="tab:red" if failed else ("darkorange" if scene.run.status == "early" else "0.2"))
        self.clock = self.fig.text(0.01, 0.915, "", fontsize=10, va="top", family="monospace")
        key = ["vehicles " + ", ".join(f"{i + 1} {('purple', 'orange', 'brown', 'pink', 'grey', 'gold')[i % 6]}"
                                       for i in range(nv)),
               "body axes: x red, y green, z blue" if scene.quat is not None
               else "point-mass plant: no attitude, vehicles as points", "red × reference point P_r",
               "black ● load, grey: its trail and shadows", "cables by tension, dashed: slack"]
        if wps is not None:
            key.append("green □ waypoints")
        if scene.body_scale > 1.0 + 1e-9 and scene.quat is not None:
            key.append(f"bodies drawn {scene.body_scale:.1f}× true size")
        self.fig.text(0.99, 0.985, "\n".join(key), fontsize=8.5, ha="right", va="top", color="0.25",
                      linespacing=1.4)
        # Blitting: the axes, panes, labels and colour bar are drawn once; each frame restores
        # them and draws only the moving artists (several times faster than a full 3-D redraw).
        self.moving = [a for group in (self.arm_lines, self.axis_lines) for lines in group for a in lines]
        self.moving += self.center_pts + self.cable_lines + [self.trail_line, self.shadow_line, self.shadow_pts,
                                                            self.ref_pt, self.load_pt]
        for a in self.moving + [self.clock]:
            a.set_animated(True)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    @staticmethod
    def _set(line, pts):
        pts = np.asarray(pts, dtype=float).reshape(-1, 3)
        line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])

    def draw(self, k: int) -> np.ndarray:
        g = self.scene.geometry(k)
        for i in range(self.scene.n_vehicles):
            c = g.centers[i]
            self._set(self.center_pts[i], c)
            for a, line in enumerate(self.arm_lines[i]):
                self._set(line, [c, g.arms[i, a]] if g.arms is not None else np.empty((0, 3)))
            for a, line in enumerate(self.axis_lines[i]):
                self._set(line, [c, g.axes[i, a]] if g.axes is not None else np.empty((0, 3)))
            T = float(g.tension[i])
            self._set(self.cable_lines[i], g.cables[i])
            if _slack(T):
                self.cable_lines[i].set_color("0.55")
                self.cable_lines[i].set_linestyle("--")
            else:
                self.cable_lines[i].set_color(self.scene.tension_color(T, self.cmap))
                self.cable_lines[i].set_linestyle("-")
        self._set(self.trail_line, g.trail)
        ground = g.trail.copy()
        ground[:, 2] = 0.0
        self._set(self.shadow_line, ground)
        sh = np.concatenate([g.centers, g.load[None]])
        sh[:, 2] = 0.0
        self._set(self.shadow_pts, sh)
        self._set(self.load_pt, g.load)
        self._set(self.ref_pt, g.ref)
        zeta = ""
        if self.scene.n_vehicles >= 2:
            from slungload.metrics.indicators import RAD2DEG, swing_angle

            z = float(swing_angle(self.scene.r_vehicles[k], self.scene.r_load[k])) * RAD2DEG
            zeta = f"   ζ = {z:+6.2f} deg"
        tens = "  ".join(f"T{i + 1} = {T:7.1f} N" for i, T in enumerate(g.tension))
        self.clock.set_text(f"t = {g.t:7.2f} s{zeta}   {tens}")
        self.canvas.restore_region(self.background)
        for a in self.moving:
            self.ax.draw_artist(a)
        self.fig.draw_artist(self.clock)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def render_frames(run, indices, size=(1280, 720), body_scale=None, trail: float = 5.0, elev: float = 22.0,
                  azim: float = -60.0):
    """Yield RGB frames (uint8, shape (h, w, 3)) of the given sample indices."""
    painter = _VideoPainter(FormationScene(run, body_scale, trail), size, elev, azim)
    for k in indices:
        yield painter.draw(int(k))


def write_video(run, path: str | Path, fps: float = 20.0, duration: float | None = None,
                t_start: float | None = None, t_end: float | None = None, size=(1280, 720),
                body_scale: float | None = None, trail: float = 5.0, elev: float = 22.0,
                azim: float = -60.0, progress=None) -> Path:
    """Write the animation as MP4 (H.264, yuv420p) or GIF, chosen by ``path``'s suffix.

    ``size`` (width, height) in pixels; MP4 wants both divisible by 16 (the default is).
    ``progress``: None or a callable ``progress(done, total)``.
    """
    import imageio.v2 as imageio

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise AnimationError("output", str(path), f"unknown suffix {path.suffix!r}: expected one of "
                             f"{', '.join(VIDEO_SUFFIXES + HTML_SUFFIXES)}")
    w, h = (int(v) for v in size)
    if w < 64 or h < 64:
        raise AnimationError("size", size, "width and height must be at least 64 pixels")
    if suffix == ".mp4" and (w % 16 or h % 16):
        raise AnimationError("size", size, "MP4 wants width and height divisible by 16")
    run = as_run(run)
    idx, _ = frame_indices(run.t, fps, duration, t_start, t_end)
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".mp4":
        writer = imageio.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                    pixelformat="yuv420p", quality=7, macro_block_size=16)
    else:
        writer = imageio.get_writer(path, format="GIF", mode="I", duration=1000.0 / fps, loop=0)
    try:
        for n, frame in enumerate(render_frames(run, idx, (w, h), body_scale, trail, elev, azim)):
            writer.append_data(frame)
            if progress is not None:
                progress(n + 1, len(idx))
    finally:
        writer.close()
    return path


# --------------------------------------------------------------------------- HTML (plotly)
def _rgb(c) -> str:
    return "rgb({:.0f},{:.0f},{:.0f})".format(*(255 * np.asarray(c[:3])))


def _segments(pairs) -> np.ndarray:
    """[(a, b), ...] -> points a, b, NaN, ... (one line trace with gaps)."""
    out = []
    for a, b in pairs:
        out.extend([a, b, [np.nan] * 3])
    return np.asarray(out, dtype=float).reshape(-1, 3)


def _f4(a):
    return np.asarray(a, dtype=np.float32)


def _frame_traces(scene: FormationScene, g: FrameGeometry) -> list[dict]:
    """The moving traces of one frame, in a fixed order (see :func:`viewer_figure`)."""
    nv = scene.n_vehicles
    traces = []
    for i in range(nv):
        arms = _segments([(g.centers[i], g.arms[i, a]) for a in range(len(scene.arms_b))]) if g.arms is not None \
            else g.centers[i:i + 1]
        traces.append({"x": _f4(arms[:, 0]), "y": _f4(arms[:, 1]), "z": _f4(arms[:, 2])})
    for a in range(3):
        if g.axes is not None:
            seg = _segments([(g.centers[i], g.axes[i, a]) for i in range(nv)])
        else:
            seg = np.full((1, 3), np.nan)
        traces.append({"x": _f4(seg[:, 0]), "y": _f4(seg[:, 1]), "z": _f4(seg[:, 2])})
    for i in range(nv):
        T = float(g.tension[i])
        c = g.cables[i]
        traces.append({"x": _f4(c[:, 0]), "y": _f4(c[:, 1]), "z": _f4(c[:, 2]),
                       "line": {"color": "rgb(140,140,140)" if _slack(T) else _rgb(scene.tension_color(T)),
                                "width": 6, "dash": "dash" if _slack(T) else "solid"}})
    tr = g.trail
    traces.append({"x": _f4(tr[:, 0]), "y": _f4(tr[:, 1]), "z": _f4(tr[:, 2])})
    traces.append({"x": _f4(tr[:, 0]), "y": _f4(tr[:, 1]), "z": _f4(np.zeros(len(tr)))})
    traces.append({"x": _f4(g.load[:1]), "y": _f4(g.load[1:2]), "z": _f4(g.load[2:3])})
    traces.append({"x": _f4(g.ref[:1]), "y": _f4(g.ref[1:2]), "z": _f4(g.ref[2:3])})
    return traces


def viewer_figure(run, fps: float = 10.0, duration: float | None = None, t_start: float | None = None,
                  t_end: float | None = None, body_scale: float | None = None, trail: float = 5.0):
    """The interactive viewer as a plotly Figure: frames, slider, play/pause."""
    import plotly.graph_objects as go

    scene = FormationScene(run, body_scale, trail)
    run = scene.run
    idx, times = frame_indices(run.t, fps, duration, t_start, t_end)
    nv = scene.n_vehicles
    first = _frame_traces(scene, scene.geometry(int(idx[0]), HTML_TRAIL_POINTS))
    names = [f"vehicle {i + 1}" for i in range(nv)] + ["body x", "body y", "body z"] + \
            [f"cable {i + 1}" for i in range(nv)] + ["load trail", "trail shadow", "load", "reference point P_r"]
    styles = [{"mode": "lines+markers" if scene.quat is None else "lines",
               "line": {"color": VEHICLE_COLORS[i % len(VEHICLE_COLORS)], "width": 7},
               "marker": {"size": 4, "color": VEHICLE_COLORS[i % len(VEHICLE_COLORS)]}} for i in range(nv)]
    styles += [{"mode": "lines", "line": {"color": AXIS_COLORS[a], "width": 4}} for a in range(3)]
    styles += [{"mode": "lines"} for _ in range(nv)]
    styles += [{"mode": "lines", "line": {"color": "rgb(90,90,90)", "width": 3}},
               {"mode": "lines", "line": {"color": "rgb(170,170,170)", "width": 2}},
               {"mode": "markers", "marker": {"size": 7, "color": "black"}},
               {"mode": "markers", "marker": {"size": 6, "color": "#d62728", "symbol": "diamond"}}]
    fig = go.Figure()
    ref = ned_to_view(scene.r_ref[::max(1, len(scene.t) // 1000)])  # the path, thinned to ~1000 points
    fig.add_trace(go.Scatter3d(x=_f4(ref[:, 0]), y=_f4(ref[:, 1]), z=_f4(ref[:, 2]), mode="lines",
                               name="reference path", line={"color": "rgb(60,60,60)", "width": 2, "dash": "dash"}))
    wps = scene.waypoints()
    n_static = 1
    if wps is not None:
        fig.add_trace(go.Scatter3d(x=wps[:, 0], y=wps[:, 1], z=wps[:, 2], mode="markers+text", name="waypoints",
                                   text=[f"WP{j + 1}" for j in range(len(wps))],
                                   marker={"size": 5, "color": "green", "symbol": "square-open"}))
        n_static += 1
    lo_t, hi_t = scene.tension_range
    fig.add_trace(go.Scatter3d(x=[None], y=[None], z=[None], mode="markers", name="tension scale", showlegend=False,
                               hoverinfo="skip",
                               marker={"size": 0.1, "color": [lo_t], "cmin": lo_t, "cmax": hi_t,
                                       "colorscale": "Viridis", "showscale": True,
                                       "colorbar": {"title": {"text": "cable tension [N]"}, "len": 0.6}}))
    n_static += 1
    for tr, nm, st in zip(first, names, styles):
        kw = {**st, **{k: v for k, v in tr.items() if k != "line"}}
        if "line" in tr:
            kw["line"] = tr["line"]
        fig.add_trace(go.Scatter3d(name=nm, hoverinfo="name", **kw))
    moving = list(range(n_static, n_static + len(first)))
    frames = []
    for n, k in enumerate(idx):
        data = [{"type": "scatter3d", **tr} for tr in _frame_traces(scene, scene.geometry(int(k), HTML_TRAIL_POINTS))]
        frames.append(go.Frame(data=data, traces=moving, name=str(n)))
    fig.frames = frames
    lo, hi = scene.lo, scene.hi
    ms = 1000.0 / fps
    fig.update_layout(
        template="none",
        title={"text": f"{scene.title()}<br><sup>{scene.status()}</sup>", "x": 0.02,
               "font": {"color": "#b00" if run.status == "failed" else "#222"}},
        scene={"xaxis": {"title": {"text": "east [m]"}, "range": [lo[0], hi[0]]},
               "yaxis": {"title": {"text": "north [m]"}, "range": [lo[1], hi[1]]},
               "zaxis": {"title": {"text": "up [m]"}, "range": [lo[2], hi[2]]},
               "aspectmode": "manual",
               "aspectratio": dict(zip("xyz", (hi - lo) / float(np.max(hi - lo)))),
               "camera": {"eye": {"x": 1.1, "y": -1.5, "z": 0.7}}},
        height=720,
        margin={"l": 0, "r": 0, "t": 60, "b": 0},
        legend={"x": 0.0, "y": 0.9, "font": {"size": 10}},
        updatemenus=[{"type": "buttons", "direction": "left", "x": 0.0, "y": 0.0, "xanchor": "left",
                      "yanchor": "top", "pad": {"t": 40, "r": 10},
                      "buttons": [
                          {"label": "▶ play", "method": "animate",
                           "args": [None, {"frame": {"duration": ms, "redraw": True}, "fromcurrent": True,
                                           "transition": {"duration": 0}, "mode": "immediate"}]},
                          {"label": "❚❚ pause", "method": "animate",
                           "args": [[None], {"frame": {"duration": 0, "redraw": False}, "mode": "immediate",
                                             "transition": {"duration": 0}}]}]}],
        # one step per frame; their labels would overlap, so only the current one is shown
        sliders=[{"active": 0, "x": 0.2, "len": 0.78, "y": 0.0, "yanchor": "top", "pad": {"t": 30},
                  "currentvalue": {"prefix": "t = ", "suffix": " s", "font": {"size": 14, "color": "#222"}},
                  "font": {"color": "rgba(0,0,0,0)"}, "ticklen": 0, "minorticklen": 0,
                  "steps": [{"method": "animate", "label": f"{tt:.1f}",
                             "args": [[str(n)], {"frame": {"duration": 0, "redraw": True}, "mode": "immediate",
                                                 "transition": {"duration": 0}}]}
                            for n, tt in enumerate(times)]}],
    )
    return fig


def viewer_html(run, include_plotlyjs: bool | str = True, div_id: str | None = None, **options) -> str:
    """The viewer as an HTML snippet (a ``<div>`` and its script) for embedding in a page.

    ``include_plotlyjs``: True embeds plotly.js (offline; ~4.8 MB, once per page is enough:
    pass False to the later viewers of the same page). ``options``: as :func:`viewer_figure`.
    """
    fig = viewer_figure(run, **options)
    return fig.to_html(full_html=False, include_plotlyjs=include_plotlyjs, div_id=div_id,
                       auto_play=False, config={"displaylogo": False})


def write_html(run, path: str | Path, **options) -> Path:
    """Write the interactive viewer as a self-contained HTML file (plotly.js embedded)."""
    path = Path(path)
    if path.suffix.lower() not in HTML_SUFFIXES:
        raise AnimationError("output", str(path), f"expected a {' or '.join(HTML_SUFFIXES)} file")
    fig = viewer_figure(run, **options)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.write_html(path, include_plotlyjs=True, full_html=True, auto_play=False,
                   config={"displaylogo": False})
    return path


def animate(run, path: str | Path, **options) -> Path:
    """Write ``path`` by its suffix: .mp4/.gif (:func:`write_video`) or .html (:func:`write_html`)."""
    suffix = Path(path).suffix.lower()
    if suffix in HTML_SUFFIXES:
        options.pop("size", None)
        options.pop("elev", None)
        options.pop("azim", None)
        options.pop("progress", None)
        return write_html(run, path, **options)
    return write_video(run, path, **options)
