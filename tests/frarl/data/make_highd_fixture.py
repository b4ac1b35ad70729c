"""Write the tiny HighD-format fixture under tests/frarl/data/highd/ (run once; committed).

Two recordings with the real column layout. Known per-frame values, so tests can check the
pipeline exactly (k = 0, 1, ... is the frame index within a track):

recording 01
  track 1: drivingDirection 2, 260 frames, no lane change -> kept; v = 30 + 0.01 k, a = 0.01 k
  track 2: drivingDirection 1, 300 frames, no lane change -> kept; stored negated:
           xVelocity = -(25 - 0.02 k), xAcceleration = -(-0.5 + 0.002 k)
  track 3: drivingDirection 2, 300 frames, numLaneChanges 1 -> dropped
  track 4: drivingDirection 1, 200 frames -> dropped (shorter than 250)
recording 02
  tracks 1-3: drivingDirection 2, 250 frames each, a = 0.1 * id, v = 20 + id -> kept
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

HERE = Path(__file__).parent / "highd"
TRACK_COLUMNS = [
    "frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "xAcceleration",
    "yAcceleration", "frontSightDistance", "backSightDistance", "dhw", "thw", "ttc",
    "precedingXVelocity", "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
    "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId",
]  # fmt: skip
META_COLUMNS = [
    "id", "width", "height", "initialFrame", "finalFrame", "numFrames", "class",
    "drivingDirection", "traveledDistance", "minXVelocity", "maxXVelocity", "meanXVelocity",
    "minDHW", "minTHW", "minTTC", "numLaneChanges",
]  # fmt: skip
RECORDING_COLUMNS = [
    "id", "frameRate", "locationId", "speedLimit", "month", "weekDay", "startTime", "duration",
    "totalDrivenDistance", "totalDrivenTime", "numVehicles", "numCars", "numTrucks",
    "upperLaneMarkings", "lowerLaneMarkings",
]  # fmt: skip


def track(tid, first, n, direction, v, a, length=4.5, lane=2):
    rows = []
    sign = -1.0 if direction == 1 else 1.0
    x = 10.0 if direction == 2 else 400.0
    for k in range(n):
        rows.append([first + k, tid, round(x, 2), 20.0, length, 1.9, round(sign * v(k), 4), 0.0,
                     round(sign * a(k), 4), 0.0, 100.0, 100.0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0,
                     0, 0, 0, 0, lane])  # fmt: skip
        x += sign * v(k) / 25.0
    return rows


def meta(tid, first, n, direction, lane_changes, cls="Car", length=4.5):
    return [tid, length, 1.9, first, first + n - 1, n, cls, direction, 100.0, 20.0, 30.0, 25.0,
            -1, -1, -1, lane_changes]  # fmt: skip


def write(rec, tracks, metas, n_cars, n_trucks):
    row = [int(rec), 25, 2, -1.0, "09.2017", "Tue", "08:38", 20.0, 1.0, 1.0, len(metas), n_cars,
           n_trucks, "8.5;12.5", "21.5;25.5"]  # fmt: skip
    recording = pd.DataFrame([row], columns=RECORDING_COLUMNS)
    recording.to_csv(HERE / f"{rec}_recordingMeta.csv", index=False)
    pd.DataFrame(metas, columns=META_COLUMNS).to_csv(HERE / f"{rec}_tracksMeta.csv", index=False)
    frame = pd.DataFrame(tracks, columns=TRACK_COLUMNS).sort_values(["frame", "id"])
    frame.to_csv(HERE / f"{rec}_tracks.csv", index=False)


def main():
    HERE.mkdir(parents=True, exist_ok=True)
    t01 = (
        track(1, 1, 260, 2, lambda k: 30 + 0.01 * k, lambda k: 0.01 * k)
        + track(2, 5, 300, 1, lambda k: 25 - 0.02 * k, lambda k: -0.5 + 0.002 * k)
        + track(3, 1, 300, 2, lambda k: 28.0, lambda k: 0.2)
        + track(4, 1, 200, 1, lambda k: 27.0, lambda k: -0.1, length=12.0)
    )
    m01 = [meta(1, 1, 260, 2, 0), meta(2, 5, 300, 1, 0), meta(3, 1, 300, 2, 1),
           meta(4, 1, 200, 1, 0, "Truck", 12.0)]  # fmt: skip
    write("01", t01, m01, 3, 1)
    t02, m02 = [], []
    for tid in (1, 2, 3):
        t02 += track(tid, 1, 250, 2, lambda k, t=tid: 20.0 + t, lambda k, t=tid: 0.1 * t)
        m02.append(meta(tid, 1, 250, 2, 0, "Truck" if tid == 3 else "Car"))
    write("02", t02, m02, 2, 1)


if __name__ == "__main__":
    main()
