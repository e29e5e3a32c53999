"""A BOP split over many workers on Ray: ``gs2pose run``, sharded by image.

``run(dataset, models, out, workers=N, **options)`` (or ``gs2pose-ray run
--workers N`` with ``gs2pose run``'s flags) starts N Ray actors, each of
which loads a ``gs2pose.DatasetRunner`` once (the GPU context, the models,
the template banks) and keeps it. The driver hands out the split's images
one at a time to whichever actor is free; the image is the unit because the
results CSV resumes by image.

Each actor appends to its own part files, ``OUT.parts/T-PID.csv`` and
``.jsonl`` (T its start time in ns, PID its process), image by image and
synced, as ``gs2pose run`` appends to ``OUT``, and lists in ``T-PID.done``
each image once it is finished. When an actor dies (killed, out of memory,
its machine gone), Ray restarts it (``max_retries`` times; the restarted
actor writes new parts) and the image it was in is handed out again; an
image a part lists as finished is never run again, in this run or a rerun.
At the end the driver merges the parts into ``OUT`` and ``LOG``, image by
image in scene/image order, which is the order a single ``gs2pose run``
writes them in, so the files have the same rows. It holds ``OUT``'s lock
meanwhile, as ``gs2pose run`` does, so two runs cannot write one ``OUT``. A
rerun of the same command reads ``OUT`` and the parts (there are parts
only when a run was cut off before its merge) and runs only what is left.

Ray is an optional dependency: ``pip install gs2pose[ray]``.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import fcntl
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Sequence, Set, TextIO, Tuple

from . import _gs2pose

Image = Tuple[int, int]

_HEADER = "scene_id,im_id,obj_id,score,R,t,time"

# ``run``'s keywords that are ``run_args``' rather than ``gs2pose run``'s flags.
_CLUSTER_OPTIONS = ("address", "workers", "gpus_per_worker", "cpus_per_worker", "max_retries")


def run(
    dataset: "os.PathLike[str] | str",
    models: "os.PathLike[str] | str",
    out: "os.PathLike[str] | str",
    *,
    log: "os.PathLike[str] | str | None" = None,
    **options: Any,
) -> Dict[str, Any]:
    """Runs every target of ``dataset`` (as ``gs2pose run`` picks them) over
    Ray actors into the BOP results CSV ``out`` and the log ``log``, with the
    rows a single ``gs2pose run`` of the same options writes.

    ``options``: ``run_args``' keywords (``address``, ``workers``,
    ``gpus_per_worker``, ``cpus_per_worker``, ``max_retries``) and
    ``gs2pose run``'s other flags as keywords (``init="gt-noise:10,10,0"``,
    ``crop_side=32``, ``no_depth=True``, ``objects=[1, 5]``).

    Returns ``run_args``' summary.
    """
    cluster = {name: options.pop(name) for name in _CLUSTER_OPTIONS if name in options}
    args = ["--dataset", os.fspath(dataset), "--models", os.fspath(models), "--out", os.fspath(out)]
    if log is not None:
        args += ["--log", os.fspath(log)]
    args += _gs2pose.run_flags(**options)
    return run_args(args, **cluster)


def run_args(
    args: Sequence[str],
    *,
    address: Optional[str] = None,
    workers: int = 2,
    gpus_per_worker: float = 0.0,
    cpus_per_worker: float = 1.0,
    max_retries: int = 3,
) -> Dict[str, Any]:
    """``run`` for a ``gs2pose run`` command line (``args``, without ``run``).

    ``address``: the Ray cluster (``ray.init``'s; None joins the one this
    process is connected to, else starts a local one). ``workers``: how many
    actors. ``gpus_per_worker``, ``cpus_per_worker``: what each actor
    reserves. ``max_retries``: how often an image is handed out again after
    the worker running it died, and how often each worker is restarted.

    Returns a dict: ``images``, ``images_resumed`` (finished before this run),
    ``instances_ok``, ``instances_failed``, ``failures`` (``(scene_id, im_id,
    obj_id, instance, reason)``), ``runs`` (one dict per image a worker
    finished in this run: ``image``, ``pid``, ``seconds``), ``retried`` (the
    images handed out again after a worker died) and ``seconds``.
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if max_retries < 0:
        raise ValueError(f"max_retries must be at least 0, got {max_retries}")
    args = list(args)
    plan = _gs2pose.run_plan(args)  # checks the options here, before any worker starts
    out = Path(plan["out"])
    log = Path(plan["log"]) if plan["log"] is not None else None
    images: List[Image] = [(scene, im) for scene, im in plan["images"]]
    parts = out.with_name(out.name + ".parts")
    started = time.monotonic()
    out.parent.mkdir(parents=True, exist_ok=True)
    with _locked(out) as out_file:
        parts.mkdir(exist_ok=True)
        resumed = _csv_images(out) | _resumable(parts)
        todo = [image for image in images if image not in resumed]
        summary: Dict[str, Any] = {
            "images": len(images),
            "images_resumed": len(images) - len(todo),
            "instances_ok": 0,
            "instances_failed": 0,
            "failures": [],
            "runs": [],
            "retried": [],
        }
        if todo:
            _dispatch(args, parts, log is not None, todo, summary, address, workers, gpus_per_worker, cpus_per_worker, max_retries)
        _merge(out_file, log, parts)
    summary["seconds"] = time.monotonic() - started
    return summary


def _dispatch(
    args: List[str],
    parts: Path,
    has_log: bool,
    todo: List[Image],
    summary: Dict[str, Any],
    address: Optional[str],
    workers: int,
    gpus_per_worker: float,
    cpus_per_worker: float,
    max_retries: int,
) -> None:
    """Hands ``todo`` out to the actors one image at a time until each is
    finished, handing an image out again when its worker died in it."""
    ray = _import_ray()
    owns_ray = not ray.is_initialized()
    if owns_ray:
        ray.init(address=address)
    # The renderer's adapter choice (WGPU_BACKEND, WGPU_ADAPTER_NAME) goes with
    # the workers, wherever they run.
    env = {k: v for k, v in os.environ.items() if k.startswith("WGPU_")}
    worker_class = ray.remote(_Worker).options(
        num_cpus=cpus_per_worker,
        num_gpus=gpus_per_worker,
        # Ray restarts a dead worker (a new process, with new parts); the
        # driver, not Ray, hands its image out again, after checking that the
        # image did not get finished (and synced) after all.
        max_restarts=max_retries,
        max_task_retries=0,
        runtime_env={"env_vars": env} if env else None,
    )
    actors = [worker_class.remote(args, os.fspath(parts), has_log) for _ in range(min(workers, len(todo)))]
    progress = _Progress(summary["images_resumed"], summary["images"])
    queue = collections.deque(todo)
    idle = list(range(len(actors)))
    handed_out: collections.Counter = collections.Counter()
    # What each pending call is for: an image, or None for a ping of a worker
    # whose call failed, which gets no image before it answers (a call sent
    # to a worker Ray is still restarting fails at once, not for the image).
    in_flight: Dict[Any, Tuple[int, Optional[Image]]] = {}
    try:
        while queue or in_flight:
            while queue and idle:
                actor = idle.pop()
                next_image = queue.popleft()
                handed_out[next_image] += 1
                in_flight[actors[actor].run.remote(next_image)] = (actor, next_image)
            if not in_flight:
                raise RuntimeError(
                    f"gs2pose-ray: every worker died and was restarted max_retries={max_retries} times; "
                    f"{len(queue)} images left (rerun the command to resume)"
                )
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            actor, image = in_flight.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayActorError as error:
                if image is not None:
                    _hand_out_again(image, error, parts, handed_out, max_retries, queue, summary, progress)
                elif isinstance(error, ray.exceptions.ActorDiedError):
                    continue  # restarted max_retries times already: gone for good
                else:
                    time.sleep(0.2)  # still restarting
                in_flight[actors[actor].ready.remote()] = (actor, None)
                continue
            idle.append(actor)
            if image is None:
                continue
            summary["instances_ok"] += result["instances_ok"]
            summary["instances_failed"] += result["instances_failed"]
            summary["failures"] += [tuple(f) for f in result["failures"]]
            summary["runs"].append({"image": image, "pid": result["pid"], "seconds": result["seconds"]})
            progress.done(image, result)
    finally:
        for handle in actors:
            ray.kill(handle)
        if owns_ray:
            ray.shutdown()


def _hand_out_again(image, error, parts, handed_out, max_retries, queue, summary, progress) -> None:
    """After the worker running ``image`` died: queues it again, unless a part
    lists it as finished (the worker died after finishing it, before saying
    so; its counts then reach the CSV but not this summary)."""
    if image in _finished(parts):
        progress.done(image, None)
    elif handed_out[image] > max_retries:
        raise RuntimeError(
            f"gs2pose-ray: image {image[0]}:{image[1]} was handed out {handed_out[image]} times "
            f"and its worker died each time (max_retries={max_retries}); the last time: {error}"
        ) from error
    else:
        summary["retried"].append(image)
        queue.appendleft(image)
        progress.note(f"gs2pose-ray: a worker died in image {image[0]}:{image[1]}; handing it out again")


class _Worker:
    """One Ray actor: a DatasetRunner made once, and its own part files (a
    restarted actor is a new process and writes new ones)."""

    def __init__(self, args: List[str], parts: str, has_log: bool) -> None:
        self._runner = _gs2pose.DatasetRunner.from_args(args)
        self._has_log = has_log
        self._part = Path(parts) / f"{time.time_ns()}-{os.getpid()}"

    def ready(self) -> int:
        return os.getpid()

    def run(self, image: Image) -> Dict[str, Any]:
        log = self._part.with_suffix(".jsonl") if self._has_log else None
        summary = self._runner.run([(image[0], image[1])], self._part.with_suffix(".csv"), log)
        # Only now is the image finished: its rows and log lines are synced.
        with open(self._part.with_suffix(".done"), "a") as done:
            done.write(f"{image[0]}:{image[1]}\n")
            done.flush()
            os.fsync(done.fileno())
        return {**summary, "pid": os.getpid()}


class _Progress:
    """Images done / total and the rate, on the driver's stderr."""

    def __init__(self, resumed: int, total: int) -> None:
        self._done, self._total = resumed, total
        self._ran = 0
        self._started = time.monotonic()

    def done(self, image: Image, result: Optional[Dict[str, Any]]) -> None:
        self._done += 1
        self._ran += 1
        seconds = time.monotonic() - self._started
        detail = "" if result is None else f", last {image[0]}:{image[1]} in {result['seconds']:.1f} s"
        print(
            f"gs2pose-ray: {self._done}/{self._total} images, {self._ran / seconds:.3f} images/s "
            f"({seconds / self._ran:.1f} s per image){detail} ({seconds:.0f} s)",
            file=sys.stderr,
            flush=True,
        )

    def note(self, text: str) -> None:
        print(text, file=sys.stderr, flush=True)


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[TextIO]:
    """``path`` opened for appending under its exclusive lock, the one
    ``gs2pose run``'s results writer takes (flock), without waiting."""
    with open(path, "a+") as file:
        try:
            fcntl.flock(file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RuntimeError(f"{path}: another run is writing it (its lock is held)") from None
        yield file


def _image_of_row(line: str) -> Image:
    scene, im = line.split(",", 2)[:2]
    return int(scene), int(im)


def _csv_lines(path: Path) -> List[str]:
    """The rows of a results CSV, without the header and without a last line
    a worker's death cut short."""
    return [line for line in _complete_lines(path) if line.strip() and not line.startswith("scene_id")]


def _csv_images(path: Path) -> Set[Image]:
    return {_image_of_row(line) for line in _csv_lines(path)}


def _parts(parts: Path) -> List[Path]:
    """The parts' stems, oldest first (their names start with the time)."""
    return sorted((p.with_suffix("") for p in parts.glob("*.done")), key=lambda p: int(p.name.split("-")[0]))


def _done_images(part: Path) -> List[Image]:
    """The images the part ``part`` (a stem) lists as finished."""
    lines = part.with_suffix(".done").read_text().splitlines()
    return [(int(scene), int(im)) for scene, im in (line.split(":") for line in lines if line.strip())]


def _finished(parts: Path) -> Dict[Image, List[Path]]:
    """Each image the parts list as finished, with the parts that finished it."""
    finished: Dict[Image, List[Path]] = collections.defaultdict(list)
    for part in _parts(parts):
        for image in _done_images(part):
            finished[image].append(part)
    return finished


def _resumable(parts: Path) -> Set[Image]:
    """The images a rerun skips: finished in a part, with rows there. Like
    ``gs2pose run``, a rerun tries again an image whose every target failed."""
    resumable: Set[Image] = set()
    for part in _parts(parts):
        resumable |= set(_done_images(part)) & _csv_images(part.with_suffix(".csv"))
    return resumable


def _merge(out_file: TextIO, log: Optional[Path], parts: Path) -> None:
    """Appends the parts' finished images to ``OUT`` and ``LOG`` in
    scene/image order, then removes the parts. An image's rows come from the
    first part that finished it; its log lines from each part that finished
    it (two only when every target of it failed and a rerun tried again, as
    ``gs2pose run``'s log would have both). Lines of an image a worker died
    in are left out. The log is written first: a merge cut short then leaves
    the log with lines twice at worst, never the CSV with rows whose log
    lines are lost. Each part's files are read once."""
    if not parts.exists():
        return
    in_out = _csv_images(Path(out_file.name))
    rows: Dict[Image, List[str]] = {}
    log_lines: Dict[Image, List[str]] = collections.defaultdict(list)
    for part in _parts(parts):  # oldest first
        part_rows = _by_image(_csv_lines(part.with_suffix(".csv")), _image_of_row)
        part_log = _by_image(_complete_lines(part.with_suffix(".jsonl")), _image_of_record) if log is not None else {}
        for image in _done_images(part):
            if image in in_out:
                continue
            if part_rows.get(image) and image not in rows:
                rows[image] = part_rows[image]
            log_lines[image] += part_log.get(image, [])
    if log is not None:
        with open(log, "a") as log_file:
            log_file.writelines(line for image in sorted(log_lines) for line in log_lines[image])
            log_file.flush()
            os.fsync(log_file.fileno())
    # Opened for appending: every write goes to the end, whatever was read.
    out_file.seek(0)
    text = out_file.read()
    if not text:
        out_file.write(_HEADER + "\n")
    elif not text.endswith("\n"):
        out_file.write("\n")  # bop_toolkit writes no newline after the last row
    out_file.writelines(line for image in sorted(rows) for line in rows[image])
    out_file.flush()
    os.fsync(out_file.fileno())
    shutil.rmtree(parts)


def _by_image(lines: List[str], image_of) -> Dict[Image, List[str]]:
    grouped: Dict[Image, List[str]] = collections.defaultdict(list)
    for line in lines:
        grouped[image_of(line)].append(line)
    return grouped


def _image_of_record(line: str) -> Image:
    record = json.loads(line)
    return record["scene_id"], record["im_id"]


def _complete_lines(path: Path) -> List[str]:
    """The lines of ``path`` but a last one a worker's death cut short."""
    if not path.exists():
        return []
    return [line for line in path.read_text().splitlines(keepends=True) if line.endswith("\n")]


def _import_ray():
    try:
        import ray
    except ImportError as missing:
        raise ImportError("gs2pose.distributed needs Ray: pip install 'gs2pose[ray]'") from missing
    return ray


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``gs2pose-ray run [--address A] [--workers N] [--gpus-per-worker G]
    [--cpus-per-worker C] [--max-retries R] GS2POSE_RUN_FLAGS…``."""
    args = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="gs2pose-ray run",
        add_help=False,
        description="gs2pose run over Ray workers, sharded by image; every other flag is gs2pose run's.",
    )
    parser.add_argument("--address", help="the Ray cluster to join (ray.init's address, e.g. auto or ray://HEAD:10001); default: a local one")
    parser.add_argument("--workers", type=int, default=2, help="Ray actors, each with its own renderer and models (default 2)")
    parser.add_argument("--gpus-per-worker", type=float, default=0.0, help="GPUs each actor reserves (default 0)")
    parser.add_argument("--cpus-per-worker", type=float, default=1.0, help="CPUs each actor reserves (default 1)")
    parser.add_argument("--max-retries", type=int, default=3, help="times an image is handed out again after its worker died (default 3)")
    parser.add_argument("-h", "--help", action="store_true", help="this help and gs2pose run's")
    if not args or args[0] != "run":
        parser.print_usage(sys.stderr)
        print("gs2pose-ray: the command is `gs2pose-ray run …` (gs2pose-ray run --help)", file=sys.stderr)
        return 2
    ray_args, run_flags = parser.parse_known_args(args[1:])
    if ray_args.help:
        parser.print_help()
        print("\nEvery other flag is gs2pose run's:\n")
        print(_gs2pose.run_help())
        return 0
    try:
        summary = run_args(
            run_flags,
            address=ray_args.address,
            workers=ray_args.workers,
            gpus_per_worker=ray_args.gpus_per_worker,
            cpus_per_worker=ray_args.cpus_per_worker,
            max_retries=ray_args.max_retries,
        )
    except (ValueError, RuntimeError, OSError) as error:
        print(f"gs2pose-ray: {error}", file=sys.stderr)
        return 1
    for scene, im, obj, instance, reason in summary["failures"][:5]:
        print(f"failed: scene {scene} image {im} object {obj} instance {instance}: {reason}", file=sys.stderr)
    targets = summary["instances_ok"] + summary["instances_failed"]
    per_target = f", {summary['seconds'] / targets:.2f} s per target" if targets else ""
    print(
        f"gs2pose-ray: {summary['images']} images ({summary['images_resumed']} already done), "
        f"{summary['instances_ok']} instances estimated, {summary['instances_failed']} failed, "
        f"{len(summary['retried'])} handed out again, {summary['seconds']:.1f} s{per_target}",
        file=sys.stderr,
    )
    # gs2pose run's exit status: 3 when some targets failed.
    return 3 if summary["instances_failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
