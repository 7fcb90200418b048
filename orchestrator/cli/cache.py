"""``scara-cosim cache clean`` (every extracted SSP package and FMU) and ``scara-cosim cache list``."""
from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser("cache", help="list or clean the user cache of extracted SSP packages and FMUs",
                       description="The user cache holds the FMUs extracted from SSP packages (ssp/<hash>/, "
                                   "kept at most 30 days unused and 2 GiB in all, the least recently used "
                                   "removed first) and the FMUs extracted for running (foreign-*/). "
                                   "'clean' removes them all; the built FMUs (fmus/) stay.")
    p.add_argument("action", choices=("clean", "list"), help="clean: remove them; list: show them")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from scara_cosim.fmutools.locations import cache_dir
    from scara_cosim.interop import ssp_source
    if args.action == "list":
        listed = ssp_source.entries()
        for path, _, size in listed:
            print(f"{path}  {size / 1e6:.1f} MB")
        print(f"{len(listed)} extracted package(s) in {ssp_source.cache_root()}")
        return 0
    n, freed = ssp_source.clean()
    print(f"removed {n} extracted package(s) and FMU folder(s) from {cache_dir()}, {freed / 1e6:.1f} MB freed")
    return 0
