"""JAX's persistent compilation cache for the entry points: the warm start.

A seed of the button study compiles ~20 XLA programs (the HSMMs' EM, the duration M-step,
the filters), ~6 s of its ~15 s preparation; with the cache on disk a second run loads them
instead (docs/performance.md has the measured cold and warm preparation).

The cache folder is a global JAX setting, so the library's modules never call this: only the
entry points do (``hsmmgmr.cli.main``, the studies' and the sweep's command lines, and their
worker processes through :class:`Enable`). A program that imports :mod:`hsmmgmr` keeps its
own JAX configuration.

The folder: ``$HSMMGMR_COMPILE_CACHE`` when it names one; else the user cache folder
(``platformdirs.user_cache_dir("hsmmgmr")/jax`` when platformdirs is installed; else
``$XDG_CACHE_HOME/hsmmgmr/jax``, by default ``~/.cache/hsmmgmr/jax``; macOS
``~/Library/Caches/hsmmgmr/jax``; Windows ``%LOCALAPPDATA%/hsmmgmr/jax``).
``HSMMGMR_COMPILE_CACHE=0`` (or ``off``) turns it off, as the ``--no-compile-cache`` flags do;
a folder the user already gave JAX (``JAX_COMPILATION_CACHE_DIR``) is kept as it is.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

#: Environment variable: ``0``/``off`` turns the cache off, a path moves it.
ENV = "HSMMGMR_COMPILE_CACHE"
_OFF = ("0", "off", "false", "no", "none")
_ON = ("", "1", "on", "true", "yes")


def default_dir() -> Path:
    """The user cache folder of the compiled programs (module docstring)."""
    try:
        import platformdirs
    except ImportError:
        platformdirs = None
    if platformdirs is not None:
        return Path(platformdirs.user_cache_dir("hsmmgmr")) / "jax"
    home = Path.home()
    if sys.platform == "darwin":
        base = home / "Library" / "Caches"
    elif os.name == "nt":
        base = Path(os.environ.get("LOCALAPPDATA") or home / "AppData" / "Local")
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or home / ".cache")
    return base / "hsmmgmr" / "jax"


def resolve(folder: str | os.PathLike | None = None) -> Path | None:
    """The folder to use: None when ``$HSMMGMR_COMPILE_CACHE`` turns the cache off, else
    ``folder``, else the variable's path, else :func:`default_dir`."""
    env = os.environ.get(ENV, "").strip()
    if env.lower() in _OFF:
        return None
    if folder is not None:
        return Path(folder)
    if env.lower() not in _ON:
        return Path(env).expanduser()
    return default_dir()


def enable(folder: str | os.PathLike | None = None) -> Path | None:
    """Point JAX's persistent compilation cache at :func:`resolve`'s folder; return it (None:
    off, or the folder cannot be made). For entry points only (module docstring).

    Every program is cached, however short its compile: most of the study's compile in well
    under JAX's default threshold of 1 s, and together they are the ~6 s a warm start saves.
    """
    import jax

    d = resolve(folder)
    if d is None:
        return None
    own = jax.config.jax_compilation_cache_dir
    if own:  # the user's own setting wins
        return Path(own)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None  # a read-only home: run cold rather than fail
    jax.config.update("jax_compilation_cache_dir", str(d))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return d


@dataclass(frozen=True)
class Enable:
    """:func:`enable` as a picklable callable: the setup an executor runs once in each worker
    process (spawned processes and Ray workers do not inherit the parent's JAX settings)."""

    folder: str | None = None

    def __call__(self) -> None:
        enable(self.folder)
