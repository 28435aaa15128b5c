"""Helpers of the documentation build (docs/conf.py): the gallery's image scraper and the
argument parser the CLI reference is generated from."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path
from typing import Any

from ballbeam_cpp.cli import _build_parser


def png_scraper(block: Any, block_vars: dict[str, Any], gallery_conf: dict[str, Any]) -> str:
    """Move the PNG files an example's code block wrote into the gallery's images.

    The examples draw with the package's own functions (``ballbeam_cpp.plot``), which write PNG
    files instead of leaving pyplot figures open. sphinx-gallery runs an example in its own
    folder (docs/examples), so each PNG there is the example's; it is moved, which leaves the
    folder as it was.
    """
    from sphinx_gallery.scrapers import figure_rst

    folder = Path(block_vars["src_file"]).parent
    written = sorted(folder.glob("*.png"), key=lambda path: path.stat().st_mtime)
    targets = []
    for png, target in zip(written, block_vars["image_path_iterator"]):
        shutil.move(str(png), target)
        targets.append(target)
    return figure_rst(targets, gallery_conf["src_dir"])


def _literal(text: str | None) -> str | None:
    """A help text written for a terminal ("limit |u| <= UMAX") with reST's markup escaped."""
    return None if text is None else text.replace("|", r"\|").replace("*", r"\*")


def _escape(parser: argparse.ArgumentParser) -> None:
    """Escape the help texts of ``parser`` and of its subcommands' parsers, in place."""
    parser.description = _literal(parser.description)
    parser.epilog = _literal(parser.epilog)
    for action in parser._actions:
        action.help = _literal(action.help)
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                choice.help = _literal(choice.help)
            for sub in action.choices.values():
                _escape(sub)


def cli_parser() -> argparse.ArgumentParser:
    """The parser of ``ballbeam-cpp`` (``ballbeam_cpp.cli``), its help texts escaped for reST."""
    parser = _build_parser()
    _escape(parser)
    return parser


class ExampleOrder:
    """The gallery's order (sphinx-gallery's ``within_subsection_order``): the paper's figure
    first, then limits, sweeps, controllers and rating maps; any other example after them, by
    name."""

    ORDER = (
        "plot_figure2.py",
        "plot_limits.py",
        "plot_sweep.py",
        "plot_compare.py",
        "plot_rating_map.py",
    )

    def __init__(self, src_dir: str) -> None:
        self.src_dir = src_dir

    def __call__(self, filename: str) -> tuple[int, str]:
        name = Path(filename).name
        return (self.ORDER.index(name) if name in self.ORDER else len(self.ORDER), name)
