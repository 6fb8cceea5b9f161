"""Run by tests/test_export.py in the LeRobot environment (make lerobot-env): load a dataset with
LeRobot's own LeRobotDataset and print what it holds as JSON."""

import json
import sys

from ledataset.datasets.lerobot_dataset import LeRobotDataset

dataset = LeRobotDataset("spiralkit/export", root=sys.argv[1])
keys = ("observation.state", "action", "observation.sticks", "observation.hand")
frames = [dataset[i] for i in range(len(dataset))]
print(
    json.dumps(
        {
            "frames": len(dataset),
            "episodes": dataset.num_episodes,
            "fps": dataset.fps,
            "tasks": [f["task"] for f in frames],
            "episode_index": [int(f["episode_index"]) for f in frames],
            "timestamp": [float(f["timestamp"]) for f in frames],
            **{key: [f[key].tolist() for f in frames] for key in keys},
        }
    )
)
