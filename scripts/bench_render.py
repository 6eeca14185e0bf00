"""Frames per second of the synthetic vineyard renderer on one core, at 224x224 and 640x480, per row layout and
realism level.

    OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 python scripts/bench_render.py [--frames 60] [--site grugliasco]
                                                                       [--layouts vsp,pergola,orchard]

Each frame is a new pose along a drive with terrain pitch/roll (so the homography path is timed) and sensor
noise, as `vinetrain synth` renders them; `field` frames also get the robot's motion (rolling shutter, blur).
OpenCV is held to one thread; the numpy work is single-threaded. Besides wall-clock rates it prints rates
from this process's CPU time, which other jobs on a shared machine disturb much less.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import cv2
import numpy as np

from vinetrain.world import Motion, Pose, make_world, render
from vinetrain.world.field import REALISM
from vinetrain.world.overhead import LAYOUTS


def bench(world, size: tuple[int, int], frames: int) -> tuple[float, float]:
    """(frames/s from the median wall time, frames/s from CPU time)."""
    times, cpu_start = [], time.process_time()
    motion = Motion(speed=1.1, yaw_rate=0.1, pitch_rate=0.05)
    for i in range(frames):
        base = world.layout.pose_on_midline(10.0 + 0.9 * i, yaw_offset=math.radians(((i % 3) - 1) * 23.5))
        pose = Pose(base.x, base.y, base.yaw, pitch=0.01 * math.sin(i), roll=0.01 * math.cos(i))
        start = time.perf_counter()
        render(world, pose, size, rng=np.random.default_rng(i), motion=motion)
        times.append(time.perf_counter() - start)
    return 1.0 / statistics.median(times), frames / (time.process_time() - cpu_start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--site", default="grugliasco")
    parser.add_argument("--layouts", default=",".join(LAYOUTS))
    args = parser.parse_args()
    cv2.setNumThreads(1)
    print(f"{'layout':>7}  {'realism':>7}  {'size':>9}  {'wall fps (median)':>17}  {'cpu-time fps':>12}")
    for layout in args.layouts.split(","):
        for realism in REALISM:
            world = make_world(args.site, seed=0, realism=realism, layout=layout)
            render(world, world.layout.pose_on_midline(5.0), (64, 48))  # warm-up
            for size in ((224, 224), (640, 480)):
                wall_fps, cpu_fps = bench(world, size, args.frames)
                print(f"{layout:>7}  {realism:>7}  {size[0]:>4}x{size[1]:<4}  {wall_fps:>17.1f}  {cpu_fps:>12.1f}")


if __name__ == "__main__":
    main()
