#!/usr/bin/env python3
"""Ours beside PCL's tabletop pipeline, in one run, on the same frames.

Needs Debian's libpcl-dev (for bench-peers/pcl_tabletop.cpp) and a release
build of robot-agent. Frames: the real Kinect frame of the tests, and the
eight Table II scenes (finished, seed 1) from both simulated sensors, in the
camera frame with the pose in VIEWPOINT. Prints one JSON object per frame.

    g++ -O2 -std=c++17 bench-peers/pcl_tabletop.cpp -o /tmp/pcl_tabletop \\
        $(pkg-config --cflags --libs pcl_segmentation pcl_filters pcl_io)
    cargo build --release -p robot-agent
    python3 bench-peers/compare_pcl.py
"""
import json
import os
import subprocess
import tempfile

AGENT = "target/release/robot-agent"
PCL = os.environ.get("PCL_TABLETOP", "/tmp/pcl_tabletop")
REAL = "robot-agent/tests/data/real-kinect/frame_20121214T142255.814212.pcd"
PRODUCT = {1: "tin can", 2: "tin can", 3: "tin can", 4: "cereal box", 5: "toothpaste", 6: "tin can", 7: "soda can", 8: "candy bag"}
ITEMS = {1: 4, 2: 8, 3: 4, 4: 3, 5: 3, 6: 9, 7: 9, 8: 6}


def run(*args):
    return json.loads(subprocess.run(args, capture_output=True, text=True, check=True).stdout)


def pcl(path):
    full = run(PCL, path, "0", "3")
    voxel = run(PCL, path, "0.01", "5")
    return {"pcl_full_ms": full["ms_total"], "pcl_full_clusters": full["clusters"], "pcl_voxel_ms": voxel["ms_total"], "pcl_voxel_clusters": voxel["clusters"]}


def ours(path, *extra):
    result = run(AGENT, "perceive", path, "--repeats", "21", "--json", *extra)
    objects = [{k: o[k] for k in ("kind", "camera_xyz", "footprint", "height_m", "points", "truncated", "position", "stack")} for o in result["objects"]]
    return result["ms_median"], objects


def main():
    ms, objects = ours(REAL)
    print(json.dumps({"frame": "real kinect", **pcl(REAL), "ours_ms": ms, "ours": objects}))
    with tempfile.TemporaryDirectory() as tmp:
        for sensor in ("clean", "realistic"):
            for task in range(1, 9):
                path = os.path.join(tmp, f"task{task}-{sensor}.pcd")
                subprocess.run([AGENT, "sim-scene", "--task", str(task), "--seed", "1", "--sensor", sensor, "--out", path, "--encoding", "binary"], check=True, capture_output=True)
                ms, objects = ours(path, "--viewpoint", "--product", PRODUCT[task])
                on_board = [o for o in objects if abs(o["position"][2] - 0.8) < 0.02 + 0.3 * o["stack"]]
                row = {
                    "frame": f"task {task} {sensor}",
                    "items": ITEMS[task],
                    **{k: (len(v) if isinstance(v, list) else v) for k, v in pcl(path).items()},
                    "ours_ms": ms,
                    "ours_products": sum(o["kind"] == "product" for o in on_board),
                    "ours_unknown": sum(o["kind"] == "unknown" for o in on_board),
                }
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
