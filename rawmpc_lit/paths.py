"""Where the project's files are, and what a run or evaluation directory must hold."""

from collections.abc import Iterable
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = PROJECT_ROOT / "conf"


def missing_files(directory: Path, names: Iterable[str]) -> list[str]:
    """The ``names`` that are not files in ``directory`` (all of them where it does not exist),
    so that a command can say what a finished run or evaluation lacks before it loads any."""
    return [name for name in names if not (Path(directory) / name).is_file()]
