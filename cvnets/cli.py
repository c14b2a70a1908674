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
    """Let configs place outputs relative to the repository, not to whatever directory we run from;
    register the resolvers the configs use to name run dirs alike in every process of a launch."""
    os.environ.setdefault("PROJECT_ROOT", str(Path(script).resolve().parent))
    from omegaconf import OmegaConf

    from cvnets import distributed

    try:
        distributed.check_launch(sys.argv[1:])
    except CvnetsError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    for name in ("run_name", "log_suffix", "hydra_subdir", "gpus_per_node"):
        if not OmegaConf.has_resolver(f"cvnets.{name}"):
            OmegaConf.register_new_resolver(f"cvnets.{name}", getattr(distributed, name), use_cache=True)
