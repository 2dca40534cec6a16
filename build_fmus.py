"""Build WallMo's three FMUs and the SSP, deterministically and incrementally.

    python build_fmus.py [--out build] [--force] [--reference]
    python build_fmus.py --embed-profile my.csv build/WallMoJoystick-my.fmu

Outputs in ``build/``: WallMoPlant.fmu, WallMoController.fmu, WallMoJoystick.fmu
and WallMo.ssp (SystemStructure.ssd, resources/*.fmu, resources/*.ssv), then the
core modules each FMU bundles; ``ssp/`` is regenerated from the slaves and the scenarios.  The build itself is the
package :mod:`wallmo.system.fmu_build`; this script is its command line.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

#: This script's checkout.  Its src/ goes first on the path: the build reads the core, fmus/ and
#: ssp/ of the checkout the imported wallmo lives in, and wallmo may be installed (editable)
#: from another checkout, whose sources this script would otherwise build.
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "src"))

from wallmo.system.fmu_build import ROOT, SLAVES, build_all, bundle_summary  # noqa: E402
from wallmo.system.ssp.format import embed_profile  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="build", help="output folder (default: build/)")
    ap.add_argument("--force", action="store_true", help="rebuild everything")
    ap.add_argument("--embed-profile", nargs=2, metavar=("CSV", "OUT_FMU"),
                    help="also write a joystick FMU copy playing CSV by default")
    ap.add_argument("--reference", action="store_true",
                    help="also rewrite each FMU's reference result CSVs and readme variable table in fmus/")
    args = ap.parse_args(argv)
    if ROOT != HERE:        # wallmo was imported from elsewhere before this script could choose
        print(f"build_fmus: wallmo is imported from {ROOT}, not from this checkout {HERE}", file=sys.stderr)
        return 1
    try:
        paths = build_all(args.out, args.force)
        for p in paths.values():
            print(p)
        for line in bundle_summary():
            print(line)
        if args.reference:
            from wallmo.system.export.reference import write_all
            for p in write_all({m: paths[m] for m in SLAVES}, ROOT):
                print(p)
        if args.embed_profile:
            print(embed_profile(paths["WallMoJoystick"], *args.embed_profile))
    except (ValueError, RuntimeError) as e:
        print(f"build_fmus: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
