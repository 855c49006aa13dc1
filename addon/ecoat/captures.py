"""Captured photographs to a dataset (no bpy): `ecoat import images` running
in the background, so that a UI can show its progress and cancel it, as
packing.PackJob does for packs. The dataset appears only when complete:
ecoat writes a temporary file and renames it at the end; a cancelled job's
temporary file is removed.
"""

from __future__ import annotations

import subprocess
import threading
from dataclasses import dataclass
from pathlib import Path

from . import cli_log, outputs, paths
from .errors import EcoatError


@dataclass(frozen=True)
class CaptureOptions:
    """What `ecoat import images` takes besides the table (see its --help)."""

    white_reference: Path | None = None
    markers: bool = True  # find the fiducial markers; False: the whole photo is the tile
    tile_size: int = 64  # px
    tile_mm: float = 5.0  # the tile's edge on the sample
    allow_missing: bool = False

    def arguments(self) -> list[str]:
        args = ["--tile-size", str(self.tile_size), "--tile-mm", repr(float(self.tile_mm))]
        if self.white_reference is not None:
            args += ["--white-reference", str(self.white_reference)]
        # ecoat refuses to guess the tile: the markers, or the whole photo said so.
        args += ["--markers", "auto"] if self.markers else ["--whole-photo"]
        if self.allow_missing:
            args.append("--allow-missing")
        return args


def default_output(table: Path) -> Path:
    """The dataset next to its table: captures.csv -> captures.exr."""
    return table.with_suffix(".exr")


class ImportJob:
    """`ecoat import images TABLE --out OUT` in the background."""

    def __init__(self, table: Path, out: Path, options: CaptureOptions | None = None):
        self.table, self.out = Path(table), Path(out)
        options = options or CaptureOptions()
        self._records: list[cli_log.Record] = []
        self._fraction = 0.0
        # With a white reference its photos are a pass of their own, before the sample's.
        self._passes, self._pass, self._what = (2 if options.white_reference is not None else 1), -1, None
        self._lock = threading.Lock()
        self._process = subprocess.Popen(
            [
                str(paths.ecoat_binary()),
                *"--log-level info import images".split(),
                str(self.table),
                "--out",
                str(self.out),
                *options.arguments(),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env=cli_log.environment(),
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self._process.stderr is not None
        for line in self._process.stderr:
            record = cli_log.parse(line)
            if record is None:
                continue
            with self._lock:
                self._records.append(record)
                progress = record.progress
                if progress is not None:
                    if progress.what != self._what:
                        self._what, self._pass = progress.what, min(self._pass + 1, self._passes - 1)
                    self._fraction = (self._pass + progress.fraction) / self._passes

    def progress(self) -> float:
        """Fraction done, 0 to 1, from ecoat's progress records."""
        with self._lock:
            return self._fraction

    def done(self) -> bool:
        return self._process.poll() is not None

    def result(self) -> Path:
        """Waits for the import; the dataset's path, or EcoatError with ecoat's message."""
        self._process.wait()
        self._reader.join()
        if self._process.returncode != 0:
            with self._lock:
                errors = [r.message for r in self._records if r.level == "error"]
            raise EcoatError(
                errors[-1] if errors else f"table '{self.table}': ecoat import failed ({self._process.returncode})"
            )
        if not self.out.is_file():
            raise EcoatError(f"table '{self.table}': ecoat import wrote no '{self.out}'")
        return self.out

    def warnings(self) -> list[str]:
        with self._lock:
            return [r.message for r in self._records if r.level == "warning"]

    def cancel(self) -> None:
        if self._process.poll() is None:
            self._process.terminate()
            self._process.wait()
        # The import's temporary, where the signal did not reach its cleanup.
        outputs.remove_stale_partials([self.out])


def start_import(table: str | Path, out: str | Path | None = None, options: CaptureOptions | None = None) -> ImportJob:
    table = Path(table)
    if not table.is_file():
        raise EcoatError(f"table '{table}': file not found")
    return ImportJob(table, Path(out) if out else default_output(table), options)
