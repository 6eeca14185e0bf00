"""`vinetrain synth`: drive a robot through synthetic vineyards and write what its RGB-D camera sees.

For each site and each of the paper's three camera orientations, one drive along a corridor: frames one in 25
of a 30 FPS camera on a robot at walking speed, with small lateral offsets, heading noise and terrain bumps that
vary smoothly along the drive, so that consecutive files are a sequence a controller can be evaluated on.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vinetrain import __version__
from vinetrain.annotations.write import AnnotatedImage, via2_project
from vinetrain.core import paper
from vinetrain.core.config import at_least, check_choices, in_range, setting
from vinetrain.core.errors import VinetrainError
from vinetrain.core.figures import write_video
from vinetrain.core.io import check_outputs, staged_dir, write_csv, write_depth, write_json, write_mask, write_rgb
from vinetrain.core.parallel import map_ordered
from vinetrain.core.progress import track
from vinetrain.core.run import RunOptions
from vinetrain.world import Motion, Pose, World, make_world, photo, render
from vinetrain.world.annotator import rough_polygons
from vinetrain.world.appearance import site_seed
from vinetrain.world.field import Realism
from vinetrain.world.overhead import Layout

MANIFEST_COLUMNS = ("file", "site", "orientation", "sequence_index", "x", "y", "yaw", "lateral_offset", "heading_error")
WALKING_SPEED = 1.1  # m/s
RUN_UP_M = 8.0  # drives start at least this far into the rows, so the first frame already looks down a corridor


@dataclass(frozen=True)
class SynthConfig:
    sites: list[str] = setting(help="Site names. 'grugliasco' and 'baone' are presets modelled on "
                               "the paper's two vineyards; any other name is a random site drawn from the name and "
                               "the seed.", factory=lambda: ["grugliasco", "baone"])
    frames: int = setting(40, "Frames per site and camera orientation (centre, left, right).")
    seed: int = setting(0, "Seed of the worlds and drives: same seed, same bytes.")
    width: int = setting(640, "Frame width in pixels.")
    height: int = setting(480, "Frame height in pixels.")
    video: bool = setting(False, "Also write one 30 FPS MP4 per site and orientation.")
    curve_radius: float | None = setting(None, "Curved rows of this radius in metres (> 0 bends left, < 0 right; "
                                         "unset: straight rows).")
    side_yaw_deg: float = setting(23.5, "Camera yaw of the left/right drives (puts the corridor near x = 44 / 180 "
                                  "of 224, as in Table II).")
    lateral_amplitude: float = setting(0.08, "Lateral wander along a drive, metres.")
    heading_amplitude_deg: float = setting(2.0, "Heading noise along a drive, degrees.")
    bump_amplitude_deg: float = setting(1.0, "Terrain pitch and roll of the camera, degrees.")
    jpeg_quality: int = setting(92, "JPEG quality of the RGB frames.")
    workers: int = setting(1, "Processes rendering the drives (one per site and camera orientation; 0: all "
                           "cores). The frames are the same for any number.")
    realism: Realism = setting(
        "clean", "How hard the world is to see: 'clean' (even light, clean sky and ground, exact depth) or 'field' "
        "(leaves, hard sun and shadows, auto-exposure, weeds, tracks, trees past the rows, RealSense-like depth, "
        "motion blur, JPEG; docs/synthetic.md) or 'photo' (field with the camera, wide-angle lens, growth stages, "
        "tree lines and carrier's shadow of real rows' footage; docs/real_rows.md).")
    layout: Layout = setting(
        "vsp", "Row layout: 'vsp' (hedge rows, sky over the corridor), 'pergola' (a trellis at about 2 m whose "
        "canopy covers the corridor) or 'orchard' (trees 3-4.5 m tall whose crowns meet over it; "
        "docs/synthetic.md).")

    def __post_init__(self) -> None:
        source = "synth settings"
        check_choices(source, self)
        if not self.sites:
            raise VinetrainError(f"{source}: no sites given: pass --sites, e.g. --sites grugliasco,baone")
        if len(set(self.sites)) != len(self.sites):
            raise VinetrainError(f"{source}: sites lists a site twice: {','.join(self.sites)}")
        for site in self.sites:
            if not site or any(c in site for c in "/\\") or site.startswith("."):
                raise VinetrainError(f"{source}: site name {site!r} cannot be used as a folder name")
        at_least(source, "frames", self.frames, 1)
        at_least(source, "workers", self.workers, 0)
        in_range(source, "width", self.width, 16, 4096)
        in_range(source, "height", self.height, 16, 4096)
        # Beyond these the drive leaves its corridor or the camera looks at the sky or into the ground.
        in_range(source, "side_yaw_deg", self.side_yaw_deg, 0.0, 45.0)
        in_range(source, "lateral_amplitude", self.lateral_amplitude, 0.0, 0.4)
        in_range(source, "heading_amplitude_deg", self.heading_amplitude_deg, 0.0, 15.0)
        in_range(source, "bump_amplitude_deg", self.bump_amplitude_deg, 0.0, 10.0)
        in_range(source, "jpeg_quality", self.jpeg_quality, 1, 100)
        if self.curve_radius is not None and not (math.isfinite(self.curve_radius) and self.curve_radius != 0):
            raise VinetrainError(f"{source}: curve_radius = {self.curve_radius!r} is not a radius in metres (leave "
                                 "it unset for straight rows)")


@dataclass(frozen=True)
class Wobble:
    """A smooth random signal of the distance driven: a sum of sines with random wavelengths and phases."""

    amplitudes: np.ndarray
    wavelengths: np.ndarray
    phases: np.ndarray

    @classmethod
    def draw(cls, rng: np.random.Generator, amplitude: float, wavelengths: tuple[float, float], n: int = 3) -> Wobble:
        weights = rng.uniform(0.5, 1.0, n)
        return cls(amplitude * weights / weights.sum(), rng.uniform(*wavelengths, n), rng.uniform(0, 2 * np.pi, n))

    def __call__(self, s: float) -> float:
        return float(np.sum(self.amplitudes * np.sin(2 * np.pi * s / self.wavelengths + self.phases)))


@dataclass(frozen=True)
class Drive:
    site: str
    orientation: str
    corridor: int
    start: float
    yaw_offset: float
    lateral: Wobble
    heading: Wobble
    pitch: Wobble
    roll: Wobble
    line: float = 0.0  # metres from the corridor's middle the drive keeps to (photo level: walking beside a row)

    def pose(self, world: World, video_frame: int) -> tuple[Pose, float, float]:
        """Pose at a video frame (30 FPS) of the drive, with its lateral offset and heading error."""
        s = WALKING_SPEED * video_frame / paper.CAMERA_FPS
        layout = world.layout
        a = self.start + s
        offset = self.line + self.lateral(s)
        mid = layout.corridor_midlines()[self.corridor]
        x, y = layout.to_world(a, mid + offset)
        heading_error = self.yaw_offset + self.heading(s)
        pose = Pose(float(x), float(y), float(layout.heading(a)) + heading_error, self.pitch(s), self.roll(s))
        return pose, offset, heading_error

    def motion(self, world: World, video_frame: int) -> Motion:
        """The camera's motion at a video frame: rates from the pose one video frame later."""
        pose, _, _ = self.pose(world, video_frame)
        after, _, _ = self.pose(world, video_frame + 1)
        fps = paper.CAMERA_FPS
        return Motion(speed=WALKING_SPEED, yaw_rate=(after.yaw - pose.yaw) * fps,
                      pitch_rate=(after.pitch - pose.pitch) * fps)


def plan_drive(world: World, config: SynthConfig, orientation: str) -> Drive:
    rng = np.random.default_rng([site_seed(world.name, config.seed), paper.ORIENTATIONS.index(orientation)])
    n_corridors = world.layout.n_rows - 1
    # Keep two rows on either side of the corridor so that the camera never looks past the vineyard's edge.
    corridor = int(rng.integers(2, n_corridors - 2)) if n_corridors > 4 else n_corridors // 2
    length = drive_length(config.frames)
    start = float(rng.uniform(RUN_UP_M, max(RUN_UP_M, world.layout.length - length - RUN_UP_M)))
    yaw = {"centre": 0.0, "left": -1.0, "right": 1.0}[orientation] * math.radians(config.side_yaw_deg)
    drive = Drive(
        site=world.name,
        orientation=orientation,
        corridor=corridor,
        start=start,
        yaw_offset=yaw,
        lateral=Wobble.draw(rng, config.lateral_amplitude, (4.0, 20.0)),
        heading=Wobble.draw(rng, math.radians(config.heading_amplitude_deg), (3.0, 12.0)),
        pitch=Wobble.draw(rng, math.radians(config.bump_amplitude_deg), (0.4, 2.0)),
        roll=Wobble.draw(rng, math.radians(config.bump_amplitude_deg), (0.5, 2.5)),
    )
    if world.photo is None:
        return drive
    # Drawn last, so that the clean and field levels' drives stay the same.
    line = photo.walking_line(rng, world.layout.spacing, world.appearance.canopy_thickness[1])
    return dataclasses.replace(drive, line=line)


def drive_length(frames: int) -> float:
    return WALKING_SPEED * frames * paper.FRAME_STRIDE / paper.CAMERA_FPS


def frame_name(site: str, orientation: str, index: int) -> str:
    return f"{site}_{orientation}_{index:04d}"


def synth(out: str | Path, config: SynthConfig, run: RunOptions | None = None) -> Path:
    """Write the synthetic data set of `config` to `out` (layout in data/README.md); returns `out`.

    The drives (one per site and camera orientation) render in `config.workers` processes; every frame is a pure
    function of the config, so the files are the same for any number of workers.
    """
    out = Path(out)
    jobs = [(site, orientation) for site in config.sites for orientation in paper.ORIENTATIONS]
    try:
        worlds = {site: site_world(site, config) for site in config.sites}
    except VinetrainError as exc:
        raise VinetrainError(f"cannot build the vineyard: {exc}") from exc
    overwrite = (run or RunOptions()).overwrite
    check_outputs({"OUT": out}, [], overwrite, folders=("OUT",))  # its config file may not be inside
    with staged_dir(out, overwrite) as stage:
        drives = map_ordered(_write_drive, [_DriveJob(site, orientation, config, stage) for site, orientation in jobs],
                             config.workers, f"rendering {len(jobs)} drives of {config.frames} frames")
        for site in config.sites:
            written = [frame for (drive_site, _), frames in zip(jobs, drives, strict=True) if drive_site == site
                       for frame in frames]
            write_csv(stage / site / "manifest.csv", [row for _, row in written], MANIFEST_COLUMNS)
            write_json(stage / site / "via.json", via2_project([image for image, _ in written],
                                                               project_name=f"vinetrain synth {site}"))
        if config.video:
            for site, orientation in track(jobs, "writing videos", total=len(jobs)):
                write_video(stage / site / "videos" / f"{site}_{orientation}.mp4",
                            _drive_frames(worlds[site], plan_drive(worlds[site], config, orientation), config),
                            paper.CAMERA_FPS)
        write_json(stage / "synth.json", {"vinetrain": __version__, **dataclasses.asdict(config)})
    return out


def site_world(site: str, config: SynthConfig) -> World:
    """The world `config`'s drives at `site` go through: long enough for a drive and its run-up at both ends."""
    return make_world(site, config.seed, curve_radius=config.curve_radius,
                      length=drive_length(config.frames) + 2 * RUN_UP_M + 40.0, realism=config.realism,
                      layout=config.layout)


@dataclass(frozen=True)
class _DriveJob:
    site: str
    orientation: str
    config: SynthConfig
    stage: Path  # the folder being written


def _write_drive(job: _DriveJob) -> list[tuple[AnnotatedImage, dict[str, str]]]:
    """Render and write one drive's frames; their VIA entries and manifest rows, in order. A worker process
    builds the world again (a fraction of a second) rather than receive it."""
    config, site, orientation = job.config, job.site, job.orientation
    world = site_world(site, config)
    drive = plan_drive(world, config, orientation)
    site_dir = job.stage / site
    written = []
    for index in range(config.frames):
        video_frame = index * paper.FRAME_STRIDE
        pose, offset, heading_error = drive.pose(world, video_frame)
        rgb, depth, mask = render(world, pose, (config.width, config.height),
                                  rng=_frame_rng(world, config, orientation, video_frame),
                                  motion=drive.motion(world, video_frame))
        name = frame_name(site, orientation, index)
        image_path = write_rgb(site_dir / "images" / f"{name}.jpg", rgb, config.jpeg_quality)
        write_depth(site_dir / "depth" / f"{name}.png", depth)
        write_mask(site_dir / "masks" / f"{name}.png", mask)
        row = {"file": image_path.name, "site": site, "orientation": orientation, "sequence_index": str(index),
               "x": f"{pose.x:.4f}", "y": f"{pose.y:.4f}", "yaw": f"{pose.yaw:.5f}",
               "lateral_offset": f"{offset:.4f}", "heading_error": f"{heading_error:.5f}"}
        written.append((AnnotatedImage(image_path.name, image_path.stat().st_size, rough_polygons(mask)), row))
    return written


def _frame_rng(world: World, config: SynthConfig, orientation: str, video_frame: int) -> np.random.Generator:
    return np.random.default_rng(
        [site_seed(world.name, config.seed), paper.ORIENTATIONS.index(orientation), video_frame, 1]
    )


def _drive_frames(world: World, drive: Drive, config: SynthConfig) -> Iterator[np.ndarray]:
    """Every frame of the 30 FPS camera along the drive (the data set keeps one in FRAME_STRIDE of them)."""
    size = (config.width, config.height)
    for video_frame in range(config.frames * paper.FRAME_STRIDE):
        pose, _, _ = drive.pose(world, video_frame)
        rgb, _, _ = render(world, pose, size, rng=_frame_rng(world, config, drive.orientation, video_frame),
                           motion=drive.motion(world, video_frame))
        yield rgb
