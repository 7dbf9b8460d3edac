"""Writing outputs without ever losing a file.

Every file a command writes goes through :class:`AtomicFile`:

* its path is resolved (symlinks followed) and refused, in one line, if it is one of the
  command's inputs (the scenario, the city file, the log being replayed);
* an existing file is not replaced unless the command was given ``--force``;
* the bytes go to ``NAME.partial`` in the same folder (``NAME.1.partial``, … when an older one
  is there), held under an exclusive ``flock`` while it is written, so two commands writing the
  same name never share a file: the second is refused while the first runs;
* on :meth:`AtomicFile.commit` the file is flushed to disk and renamed into place, never over
  a file that appeared meanwhile unless forced; a run that is killed leaves only its partial file,
  which the log reader reads up to its last whole chunk, and the next run names it.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO

from netsim.errors import OutputError
from netsim.signals import critical

MAX_PARTIALS = 100  # NAME.partial, NAME.1.partial, ... NAME.99.partial


def _same(a: Path, b: Path) -> bool:
    try:
        return a == b or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def check_output(path: Path, inputs: Iterable[Path], force: bool, what: str = "output") -> Path:
    """The resolved output path, or :class:`OutputError` if it is an input or exists unforced."""
    target = Path(path).resolve()
    for src in inputs:
        if _same(target, Path(src).resolve()):
            raise OutputError(
                f"{path}: is an input of this command ({src}); refusing to write the {what} over it"
            )
    if target.is_dir():
        raise OutputError(f"{path}: is a directory; give a file name for the {what}")
    if target.exists() and not target.is_file():
        raise OutputError(f"{path}: is not a regular file; refusing to write the {what} there")
    if target.exists() and not force:
        raise OutputError(f"{path}: exists; pass --force to replace it, or choose another name")
    return target


def free_name(path: Path) -> Path:
    """``path`` if nothing is there (nor being written there), else the first free ``stem-N``."""
    if not path.exists() and not _partials(path):
        return path
    for n in range(2, 10_000):
        cand = path.with_name(f"{path.stem}-{n}{path.suffix}")
        if not cand.exists() and not _partials(cand):
            return cand
    raise OutputError(f"{path}: 10,000 runs of this name already; choose a name with --out")


def _partial_name(target: Path, n: int) -> Path:
    return target.with_name(f"{target.name}.partial" if n == 0 else f"{target.name}.{n}.partial")


def _partials(target: Path) -> list[Path]:
    return [p for n in range(MAX_PARTIALS) if (p := _partial_name(target, n)).exists()]


def locked_by_another(path: Path) -> bool:
    """Does another process hold ``path``'s lock (an :class:`AtomicFile` it is writing)?"""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing releases a lock we took
    return False


class AtomicFile:
    """A file written under a temporary name and renamed into place when complete."""

    def __init__(self, path: Path, inputs: Iterable[Path] = (), force: bool = False, what: str = "output"):
        self.shown = Path(path)
        self.target = check_output(path, inputs, force, what)
        self.force = force
        self.what = what
        self.stale: list[Path] = []  # partial files left by killed runs (reported, kept)
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(
                f"{path}: cannot write the {what}: cannot create its folder {self.target.parent} "
                f"({exc.strerror or exc})"
            ) from None
        self.partial, self.stream = self._claim()
        self.committed = False

    def _claim(self) -> tuple[Path, IO[bytes]]:
        for n in range(MAX_PARTIALS):
            cand = _partial_name(self.target, n)
            try:
                fd = os.open(cand, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                if locked_by_another(cand):
                    raise OutputError(
                        f"{self.shown}: another command is writing it now ({cand.name}); "
                        "wait for it or choose another name"
                    ) from None
                self.stale.append(cand)
                continue
            except OSError as exc:
                raise OutputError(
                    f"{self.shown}: cannot write the {self.what}: {exc.strerror or exc}"
                ) from None
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # ours, just created
            return cand, os.fdopen(fd, "wb")
        raise OutputError(
            f"{self.shown}: {MAX_PARTIALS} partial files of killed runs are in the way; remove them"
        )

    def commit(self) -> Path:
        """Flush, sync and move the file to its final name; the lock goes with the close."""
        if self.committed:
            return self.target
        self.stream.flush()
        os.fsync(self.stream.fileno())
        try:
            if self.force:
                os.replace(self.partial, self.target)
            else:
                try:
                    os.link(self.partial, self.target)  # atomic, and never over another file
                except FileExistsError:
                    raise OutputError(
                        f"{self.shown}: appeared while this command ran; the {self.what} is kept as "
                        f"{self.partial}"
                    ) from None
                os.unlink(self.partial)
        finally:
            self.stream.close()
        self.committed = True
        return self.target

    def abandon(self) -> Path:
        """Close without renaming: the partial file stays (a run interrupted or failed)."""
        if not self.stream.closed:
            self.stream.flush()
            self.stream.close()
        return self.partial


def write_atomic(
    path: Path, data: bytes, inputs: Iterable[Path] = (), force: bool = False, what: str = "output"
) -> Path:
    """``data`` as the file ``path``, through :class:`AtomicFile`: whole or not at all, never
    over an input, nor over an existing file unless ``force``."""
    out: AtomicFile | None = None
    try:
        with critical():  # a signal meanwhile waits until `out` is assigned: its partial is removed
            out = AtomicFile(path, inputs, force=force, what=what)
        out.stream.write(data)
        return out.commit()
    except BaseException:
        if out is not None and not out.committed:
            out.abandon()
            out.partial.unlink(missing_ok=True)
        raise


def write_folder(
    path: Path,
    files: dict[str, bytes],
    inputs: Iterable[Path] = (),
    force: bool = False,
    what: str = "folder",
    ours: Callable[[str], bool] = lambda rel: False,
) -> Path:
    """``files`` (relative path → bytes) as the folder ``path``, whole or not at all: written
    beside it under a hidden partial name and renamed into place. An existing folder is
    replaced only with ``force``, and only if every file in it is one this command writes
    (``ours`` of its relative path): never a folder of other files, one that holds an input,
    the working directory or a folder above it."""
    import shutil

    target = Path(path).resolve()
    for src in inputs:
        s = Path(src).resolve()
        if _same(target, s) or target in s.parents:
            raise OutputError(
                f"{path}: holds an input of this command ({src}); refusing to write the {what} there"
            )
    if target.exists() and not target.is_dir():
        raise OutputError(f"{path}: is a file; give a folder name for the {what}")
    if target.exists() and not force:
        raise OutputError(f"{path}: exists; pass --force to replace it, or choose another name")
    here = Path.cwd().resolve()
    if target.exists() and (target == here or target in here.parents):
        raise OutputError(f"{path}: is the working directory or holds it; refusing to replace it")
    if target.exists():
        foreign = sorted(
            str(p.relative_to(target))
            for p in target.rglob("*")
            if not p.is_dir() and not ours(p.relative_to(target).as_posix())
        )
        if foreign:
            shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
            raise OutputError(
                f"{path}: holds files this command did not write ({shown}); refusing to replace it, "
                "even with --force"
            )
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(f".{target.name}.partial-{os.getpid()}")
    old = target.with_name(f".{target.name}.old-{os.getpid()}")
    try:
        for rel, data in files.items():
            f = partial / rel
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_bytes(data)
        with critical():  # the swap and the old folder's removal whole: no stray .old- folder
            if target.exists():
                target.rename(old)
            partial.rename(target)
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        if old.exists() and not target.exists():
            old.rename(target)
        raise
    return target
