"""``python -m src.data.synthetic``: argument handling and the summary it prints."""

from __future__ import annotations

import argparse
import sys
from typing import Iterable

from .dataset import DEFAULT_IMAGES, DEFAULT_SEED, FORMATS, SyntheticError, generate, is_complete, validate
from .writers import JACQUARD_SIZE, JAW_FACTORS


def main(argv: Iterable[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m src.data.synthetic",
        description="Generate the synthetic tabletop grasp data set in the Cornell Grasp Dataset's layout "
                    "(01/ .. NN/ folders, pcdNNNNr.png, pcdNNNNcpos.txt/cneg.txt, pcdNNNNd.tiff or the point "
                    "cloud pcdNNNN.txt, z.txt), or with --format jacquard in the Jacquard layout "
                    "(Jacquard_Dataset_N/<hash>/<k>_<hash>_RGB.png, _perfect_depth.tiff, _stereo_depth.tiff, "
                    "_mask.png, _grasps.txt; 1024 x 1024). Deterministic per seed.")
    parser.add_argument("--out", required=True, help="output folder (new, empty, or an earlier synthetic set)")
    parser.add_argument("--images", type=int, default=DEFAULT_IMAGES,
                        help=f"number of images (default {DEFAULT_IMAGES}, as Cornell)")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"random seed (default {DEFAULT_SEED})")
    parser.add_argument("--format", choices=FORMATS, default="cornell",
                        help="layout to write: cornell (default) or jacquard")
    parser.add_argument("--workers", type=int, default=None,
                        help="parallel processes (default: the CPU count); the files do not depend on it")
    parser.add_argument("--force", action="store_true",
                        help="regenerate even when a complete set of these parameters is already there, and "
                             "replace a synthetic set of other parameters at --out (refused without it)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(None if argv is None else list(argv))
    try:
        validate(args.images, args.seed, args.format)
        if not args.force and is_complete(args.out, args.images, args.seed, args.format):
            layout = "" if args.format == "cornell" else f" in the {args.format} layout"
            print(f"{args.out}: a complete synthetic set ({args.images} images, seed {args.seed}){layout} is "
                  f"already there; use --force to regenerate")
            return 0
        stats = generate(args.out, args.images, args.seed, progress=not args.no_progress, workers=args.workers,
                         format=args.format, replace=args.force)
    except (SyntheticError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.format == "jacquard":
        pos, lines = stats["positives_per_image"], stats["grasp_lines_per_image"]
        print(f"wrote {stats['images']} Jacquard-layout views ({JACQUARD_SIZE}x{JACQUARD_SIZE}) of "
              f"{stats['objects']} objects in {stats['parts']} part(s) to {args.out} in {stats['seconds']} s")
        print(f"  views/object {stats['views_per_object']['mean']:.2f}; grasps/image {pos['mean']:.2f} "
              f"({pos['min']:.0f}-{pos['max']:.0f}), each at {len(JAW_FACTORS)} jaw sizes: "
              f"{lines['mean']:.1f} lines/image")
        return 0
    pos, neg = stats["positives_per_image"], stats["negatives_per_image"]
    print(f"wrote {stats['images']} images (ids {stats['first_id']:04d}..{stats['last_id']:04d}, "
          f"{stats['folders']} folders) of {stats['objects']} objects to {args.out} in {stats['seconds']} s")
    print(f"  views/object {stats['views_per_object']['mean']:.2f}; positives/image {pos['mean']:.2f} "
          f"({pos['min']:.0f}-{pos['max']:.0f}); negatives/image {neg['mean']:.2f}")
    print(f"  camouflaged: {stats['camouflaged_object_share']:.0%} of objects, "
          f"{stats['camouflaged_image_share']:.0%} of images; point cloud only: "
          f"{stats['point_cloud_only_share']:.0%} of images")
    print("  shapes (objects): " + ", ".join(f"{k} {v}" for k, v in stats["shapes_objects"].items()))
    return 0
