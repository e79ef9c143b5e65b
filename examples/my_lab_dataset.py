"""A complete user data set for rectgrasp: one class (this file) and one YAML file (``my_lab.yaml``).

The format (a made-up lab's, deliberately simple): one folder, and per sample ``<name>``

* ``<name>_rgb.png``    -- the colour image (any size, 8-bit);
* ``<name>_depth.npy``  -- depth, float ``H x W`` (metres; ``depth_scale`` converts other
  units, e.g. 0.001 for millimetres); 0 or NaN marks a missing pixel, filled in on load;
* ``<name>_grasps.csv`` -- the positive grasps, a header ``x,y,theta_deg,w,h`` and one row each:
  the centre ``(x, y)`` in pixels (x the column, y the row, from the top-left corner), the
  angle of the gripper's closing direction in degrees, **clockwise on screen** (the project's
  convention, y down: 0 = horizontal, +30 = opening direction turned 30 degrees clockwise),
  the opening ``w`` and the jaw size ``h`` in pixels;
* ``objects.csv`` (optional, in the folder) -- ``name,object`` rows: which object each sample
  shows, for ``data.split=object``.

Use it without touching ``src/``:

    cp examples/my_lab.yaml conf/data/my_lab.yaml
    python -m src.train data=my_lab data.root=/path/to/my_lab_folder

``data.source`` in that YAML is the import path of the class below,
``examples.my_lab_dataset.MyLabSource``: Python must find the ``examples`` folder, which it does
when you run from the repository root. Keep your copy anywhere on ``$PYTHONPATH`` and name it
``data.source=mymodule.MyLabSource``. Options under ``data.source_options`` become keyword
arguments of ``__init__``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from src.data.cornell import inpaint_depth, load_rgb
from src.data.sources import GraspSource
from src.grasp import grasps_to_corners

HEADER = ["x", "y", "theta_deg", "w", "h"]


class MyLabSource(GraspSource):
    """The lab's folder of ``<name>_rgb.png`` / ``<name>_depth.npy`` / ``<name>_grasps.csv`` samples."""

    def __init__(self, root, depth_scale: float = 1.0):
        self.root = Path(root).expanduser()
        if not self.root.is_dir():
            raise FileNotFoundError(f"my_lab root {str(self.root)!r} is not a folder (set data.root)")
        self.depth_scale = float(depth_scale)
        # names: stable, sorted; a sample is any <name>_grasps.csv
        self.names = sorted(p.name[: -len("_grasps.csv")] for p in self.root.glob("*_grasps.csv"))
        if not self.names:
            raise FileNotFoundError(f"no <name>_grasps.csv files in {self.root}")
        self._objects = {}
        objects = self.root / "objects.csv"
        if objects.is_file():
            with open(objects, newline="") as fh:
                self._objects = {row["name"]: row["object"] for row in csv.DictReader(fh)}

    def _file(self, i: int, suffix: str) -> Path:
        return self.root / f"{self.names[i]}_{suffix}"

    def load_rgb(self, i: int) -> np.ndarray:
        """``H x W x 3`` uint8, RGB order."""
        return load_rgb(self._file(i, "rgb.png"))

    def load_depth(self, i: int) -> np.ndarray:
        """``H x W`` float32 metres, missing pixels filled."""
        path = self._file(i, "depth.npy")
        if not path.is_file():
            raise FileNotFoundError(f"depth file {path} is missing")
        depth = np.load(path).astype(np.float32) * self.depth_scale
        holes = ~np.isfinite(depth) | (depth <= 0)
        if holes.all():
            raise ValueError(f"depth file {path} has no valid pixel")
        return inpaint_depth(depth, holes) if holes.any() else depth

    def grasps(self, i: int) -> np.ndarray:
        """The rows as ``(N, 5)`` project grasps ``(x, y, theta, w, h)``, theta in radians."""
        path = self._file(i, "grasps.csv")
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            if reader.fieldnames != HEADER:
                raise ValueError(f"{path}: the header must be {','.join(HEADER)}, found {reader.fieldnames}")
            rows = []
            for lineno, row in enumerate(reader, 2):
                try:
                    rows.append([float(row[k]) for k in HEADER])
                except (TypeError, ValueError):
                    raise ValueError(f"{path}:{lineno}: expected five numbers, found {row}") from None
        g = np.asarray(rows, dtype=np.float64).reshape(-1, 5)
        g[:, 2] = np.deg2rad(g[:, 2])        # already the project's sign: clockwise on screen
        return g

    def positives(self, i: int) -> np.ndarray:
        """``(N, 4, 2)`` rectangle corners, through the project's one geometry module."""
        return grasps_to_corners(self.grasps(i))

    def object_id(self, i: int):
        return self._objects.get(self.names[i])

    def files(self, i: int) -> list:
        """What sample ``i`` is read from: the feature cache is keyed on these files."""
        return [self._file(i, "grasps.csv"), self._file(i, "rgb.png"), self._file(i, "depth.npy")]
