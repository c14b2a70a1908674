"""Shared behaviour of the entry points: user errors print one line, no traceback, exit code 2."""

import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cvnets.errors import CvnetsError

REPO_ROOT = Path(__file__).resolve().parent.parent


def user_error(exc: BaseException) -> CvnetsError | None:
    """The CvnetsError behind `exc`, looking through the wrappers Hydra and Lightning put around it."""
    while exc is not None:
        if isinstance(exc, CvnetsError):
            return exc
        exc = exc.__cause__ or exc.__context__
    return None


def entry_point(fn: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """Wrap a Hydra task function so that a user's mistake ends the process with a clear message."""

    @functools.wraps(fn)
    def wrapper(cfg: Any) -> Any:
        try:
            return fn(cfg)
        except Exception as e:
            err = user_error(e)
            if err is None:
                raise
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)

    return wrapper


def set_project_root(script: str) -> None:
    """Let configs place outputs relative to the repository, not to whatever directory we run from."""
    os.environ.setdefault("PROJECT_ROOT", str(Path(script).resolve().parent))
