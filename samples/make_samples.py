"""Write the shipped sample demonstrations and stick script (seeded: the same files every run).

Each sample is a person drawing a spiral in the air with three LEDs on the
back of the hand, as a Visualeyez system exports it: millimetres, a lab frame
with +Y up and +Z towards the back of the room, a fractional rate near 100 Hz,
measurement noise, LEDs dropping out (written as 0,0,0), and rest before and
after the movement. Run it from the repository root:

    python samples/make_samples.py
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
RATE_HZ = 99.84
# robot = AXES @ lab, i.e. --axes=-z,-x,y: robot x = -lab z, robot y = -lab x, robot z = lab y.
AXES = np.array([[0, 0, -1], [-1, 0, 0], [0, 1, 0]], dtype=float)
LAB_ORIGIN_MM = np.array([1240.0, 1185.0, 1630.0])  # where the hand starts, in the lab
# on the back of the hand
LED_OFFSETS_MM = np.array([[0.0, 32.0, 0.0], [26.0, -16.0, 0.0], [-26.0, -16.0, 9.0]])

SPIRALS = {
    # Each person imitates one stored spiral (three times the robot's size), as in the paper's
    # experiment, with their own tilt, radius wobble and timing.
    # name: outer radius (m), turns, forward travel (m), axis tilt (deg), tilt azimuth (deg),
    # duration (s)
    "spiral_a": dict(
        radius=0.09,
        turns=2.4,
        travel=0.06,
        tilt=23.0,
        azimuth=4.0,
        duration=1.8,
        delimiter=",",
        time="time (s)",
        newline="\n",
        bom=False,
    ),
    "spiral_b": dict(
        radius=0.1125,
        turns=3.0,
        travel=0.03,
        tilt=37.0,
        azimuth=131.0,
        duration=2.0,
        delimiter="\t",
        time="time (us)",
        newline="\n",
        bom=False,
    ),
    "spiral_c": dict(
        radius=0.0675,
        turns=1.8,
        travel=0.09,
        tilt=44.0,
        azimuth=228.0,
        duration=1.6,
        delimiter=";",
        time="time_s",
        newline="\r\n",
        bom=True,
    ),
}


def _min_jerk(u: np.ndarray) -> np.ndarray:
    return u**3 * (10 - 15 * u + 6 * u * u)


def _axis_frame(tilt_deg: float, azimuth_deg: float) -> np.ndarray:
    """Rows: the spiral's axis (near straight ahead) and two directions in its plane."""
    tilt, az = np.radians(tilt_deg), np.radians(azimuth_deg)
    axis = np.array([np.cos(tilt), -np.sin(tilt) * np.sin(az), np.sin(tilt) * np.cos(az)])
    up = np.array([0.0, 0.0, 1.0]) - axis * axis[2]
    up /= np.linalg.norm(up)
    return np.stack([axis, up, np.cross(axis, up)])


def human_spiral(rng: np.random.Generator, spec: dict, t: np.ndarray) -> np.ndarray:
    """A hand spiral in the person's frame (x ahead, y left, z up), metres, with human
    irregularity."""
    # The path: an outward spiral whose radius wobbles a little, as drawn in the air.
    s = np.linspace(0.0, 1.0, 6000)
    angle = 2 * np.pi * spec["turns"] * s
    radius = (
        spec["radius"]
        * s**0.95
        * (1 + 0.02 * np.sin(3.1 * angle / spec["turns"] + rng.uniform(0, 6)))
    )
    local = np.stack([spec["travel"] * s, radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    # The timing: speed grows with the cube root of the radius (the one-third power law of drawing)
    # under a minimum-jerk envelope, with a slow wobble: people are not metronomes.
    r = np.maximum(radius, 0.15 * spec["radius"])
    dt = np.linalg.norm(np.diff(local, axis=0), axis=1) / np.cbrt(0.5 * (r[1:] + r[:-1]))
    progress = np.concatenate([[0.0], np.cumsum(dt)])
    progress /= progress[-1]
    u = np.clip(t / spec["duration"], 0.0, 1.0)
    envelope = _min_jerk(u) + 0.006 * np.sin(
        2 * np.pi * 1.3 * u + rng.uniform(0, 2 * np.pi)
    ) * np.sin(np.pi * u)
    at = np.interp(np.clip(envelope, 0.0, 1.0), progress, s)
    hand = np.stack([np.interp(at, s, local[:, k]) for k in range(3)], axis=1)
    return hand @ _axis_frame(spec["tilt"], spec["azimuth"])


def _rotation(angle: float, axis: int) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [k for k in range(3) if k != axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def leds(rng: np.random.Generator, hand_m: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Three LED positions in the lab frame, mm, shape (n_frames, 3, 3): a rigid hand that turns a
    little."""
    wrist = 0.18 * np.sin(2 * np.pi * 0.4 * t + rng.uniform(0, 6))
    out = np.empty((len(t), 3, 3))
    for f, (p, w) in enumerate(zip(hand_m, wrist, strict=True)):
        offsets = LED_OFFSETS_MM @ _rotation(w, 2).T
        centre = AXES.T @ (p * 1000.0)
        out[f] = LAB_ORIGIN_MM + centre + offsets - LED_OFFSETS_MM.mean(axis=0)
    return out + rng.normal(0.0, 0.35, out.shape)


def drop_out(rng: np.random.Generator, positions: np.ndarray) -> np.ndarray:
    """Occlude each LED a few times for 30-180 ms: Visualeyez writes 0, 0, 0."""
    out = positions.copy()
    for led in range(out.shape[1]):
        for _ in range(rng.integers(3, 7)):
            start = rng.integers(0, len(out) - 20)
            out[start : start + rng.integers(3, 18), led] = 0.0
    return out


def write_csv(path: Path, spec: dict, t: np.ndarray, positions: np.ndarray) -> None:
    d, nl = spec["delimiter"], spec["newline"]
    scale = 1e6 if "us" in spec["time"] else 1.0
    lines = ["Visualeyez VZSoft export", f"Trial{d}{path.stem}", f"Rate{d}{RATE_HZ}", f"Units{d}mm"]
    header = ["frame", spec["time"]] + [f"RH{i + 1} {a}" for i in range(3) for a in "XYZ"]
    lines.append(d.join(header))
    for f, (time, frame) in enumerate(zip(t, positions, strict=True)):
        cells = [str(f), f"{time * scale:.6f}" if scale == 1 else str(int(round(time * scale)))]
        cells += ["0" if v == 0.0 else f"{v:.2f}" for v in frame.ravel()]
        lines.append(d.join(cells))
    text = nl.join(lines) + nl
    path.write_bytes(("\ufeff" if spec["bom"] else "").encode() + text.encode())


def write_sticks(path: Path) -> None:
    """A scripted gamepad: 6 s at 50 Hz, two presses of execute."""
    t = np.arange(0.0, 6.0, 0.02)
    axes = np.stack(
        [
            0.8 * np.sin(2 * np.pi * 0.25 * t),
            np.clip(1.5 * (t - 3.0) / 3.0, -1.0, 1.0),
            -0.6 * np.ones_like(t) * (t > 1.0),
            0.5 * np.cos(2 * np.pi * 0.5 * t),
        ],
        axis=1,
    )
    execute = ((np.abs(t - 2.0) < 0.05) | (np.abs(t - 5.0) < 0.05)).astype(int)
    rows = ["time_s,axis0,axis1,axis2,axis3,button_execute"]
    rows += [
        f"{ti:.2f}," + ",".join(f"{a:.4f}" for a in row) + f",{b}"
        for ti, row, b in zip(t, axes, execute, strict=True)
    ]
    path.write_text("\n".join(rows) + "\n")


SEED = 20240611


def write_samples(out: Path = HERE, seed: int = SEED) -> None:
    """The three demonstrations and the stick script, into ``out``."""
    rng = np.random.default_rng(seed)
    for name, spec in SPIRALS.items():
        rest_before, rest_after = 1.0 + rng.uniform(0, 0.3), 1.2 + rng.uniform(0, 0.3)
        total = rest_before + spec["duration"] + rest_after
        t = np.arange(0.0, total, 1.0 / RATE_HZ)
        hand = human_spiral(rng, spec, t - rest_before)
        hand += np.cumsum(rng.normal(0, 2e-5, hand.shape), axis=0)  # slow postural drift
        write_csv(out / f"{name}.csv", spec, t, drop_out(rng, leds(rng, hand, t)))
    write_sticks(out / "sticks.csv")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=HERE, help="folder to write into (default: samples/)"
    )
    parser.add_argument(
        "--seed", type=int, default=SEED, help=f"random seed (default {SEED}: the shipped files)"
    )
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    write_samples(args.out, args.seed)
    print(f"wrote {', '.join(SPIRALS)} and sticks.csv to {args.out}")


if __name__ == "__main__":
    main()
