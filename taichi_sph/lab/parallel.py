"""A study's cases in parallel on dask.distributed (issue 17): each case is a separate
simulation, so a sweep spreads over worker processes as it is, one case per worker at a time.

    scheduler="auto"     a LocalCluster when dask.distributed is importable, the study runs on
                         the CPU and has two cases or more; in-process otherwise (the CLI's
                         default; `pip install taichi-sph[dask]` adds dask)
    scheduler="local"    a LocalCluster: one worker process per core (`workers` to choose),
                         one thread each, Taichi on that one thread (cpu_max_num_threads=1)
    scheduler="none"     in-process, one case after the other (run_study's default in Python)
    scheduler=ADDRESS    an existing scheduler, `tcp://host:port` (or host:port, or
                         ws://host:port; port 1 to 65535; no other protocol): its workers
                         need this version of taichi-sph; a worker runs one case at a time,
                         with Taichi on as many threads as the worker has
                         (`dask worker ADDRESS --nthreads 1 --nworkers N`: N at once)

The rows are those of the in-process study, in the same order (by run number, whatever
order the cases finish in); each worker builds its case from the scene name and settings
(lab/cases.py, build_case) and runs it as the in-process loop does (cases.run_row).  With
Taichi on one thread per process the numbers are those of an in-process study on one thread
to the bit; a study on several threads differs from them by round-off.  Timings are each
case's own (one thread in a LocalCluster): not comparable with a two-thread in-process
study's.  A bad value, dask missing for `local` or an ADDRESS, a scheduler that does not
answer or has no worker with taichi-sph, workers that do not answer the version check
within WORKER_TIMEOUT: SceneError before any run, nothing written.  An
ADDRESS is first probed (probe_scheduler): a dask handshake and an `identity` request under
one hard deadline of CONNECT_TIMEOUT, so that whatever listens there (a web server, a
listener that accepts and says nothing, a host that does not route) is refused in seconds:
distributed's own connect waits for the handshake without a timeout and reads a garbage
frame length as the size of an array to allocate.
"""
import asyncio
import concurrent.futures
import logging
import os
import re
import threading
from contextlib import contextmanager
from dataclasses import dataclass

from ..core.errors import SceneError

CHOICES = ("auto", "local", "none")
CONNECT_TIMEOUT = 20.0   # seconds to reach a scheduler at an ADDRESS (and to see a worker)
WORKER_TIMEOUT = 60.0    # seconds for its workers to answer worker_info (they import taichi-sph)
# tcp:// or ws:// or no scheme (dask's default is tcp); host name, IPv4 or [IPv6]; the port
# checked in address_ok.  Not tls:// (it needs certificates this CLI has no option for),
# ucx:// (an extra package) or inproc:// (a scheduler inside this very process)
_ADDRESS = re.compile(r"^(?:tcp://|ws://)?(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")
_ADDRESS_FORMS = "auto, local, none or the address of a dask scheduler, " \
                 "[tcp:// or ws://]host:port (port 1 to 65535)"
_LOCK = threading.Lock()
_TAICHI = {"thread": None}  # per worker process: the one thread that owns its Taichi runtime
_INSTALL = "pip install 'taichi-sph[dask]'"


def dask_available():
    """Whether dask.distributed can be imported here."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def cores():
    """The cores this process may run on (its affinity; os.cpu_count() elsewhere)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


@dataclass
class Plan:
    kind: str            # "none" | "local" | "address"
    workers: int = 1     # LocalCluster workers (kind "local")
    address: str = None  # kind "address"

    def describe(self):
        if self.kind == "local":
            return (f"a local dask cluster of {self.workers} worker process"
                    f"{'es' if self.workers > 1 else ''}, Taichi on one thread each")
        if self.kind == "address":
            return f"the dask scheduler at {self.address}"
        return "this process"


def plan(scheduler="none", workers=None, arch="cpu", n_cases=1):
    """Where the study's cases run (a Plan), from `scheduler` (CHOICES or an ADDRESS) and
    `workers` (a LocalCluster's worker count; default one per core, at most one per case).
    SceneError for a bad value, or for `local` or an ADDRESS without dask.distributed."""
    name = "--scheduler"
    if scheduler is None:
        scheduler = "none"
    if not isinstance(scheduler, str) or not (scheduler in CHOICES
                                              or address_ok(scheduler)):
        raise SceneError(name, scheduler, _ADDRESS_FORMS)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise SceneError("--workers", workers, "an integer >= 1")
    if workers is not None and scheduler not in ("auto", "local"):
        raise SceneError("--workers", workers, f"only with --scheduler local or auto (here "
                         f"{scheduler}: " + ("in-process, one case at a time)"
                                             if scheduler == "none" else
                                             "that cluster has its own workers)"))
    if scheduler == "none":
        return Plan("none")
    if scheduler == "auto":
        n = min(workers or cores(), n_cases)
        if not dask_available() or arch != "cpu" or n < 2:
            return Plan("none")
        return Plan("local", n)
    if not dask_available():
        raise SceneError(name, scheduler, f"none (dask.distributed is not installed: "
                         f"{_INSTALL} for a local cluster or a scheduler's address)")
    if scheduler == "local":
        return Plan("local", max(1, min(workers or cores(), n_cases)))
    return Plan("address", address=scheduler)


def address_ok(address):
    """Whether `address` is [tcp:// or ws://]host:port with a port of 1 to 65535."""
    m = _ADDRESS.match(address)
    return bool(m) and 1 <= int(m.group(2)) <= 65535


def probe_scheduler(address, timeout):
    """Connect to `address` as dask does (its handshake) and ask for its identity, all within
    `timeout` seconds, on a thread of its own with its own event loop; returns None where a
    dask scheduler answered, else what happened (a short text).  A deadline both inside
    (asyncio.wait_for cancels the pending read) and outside (_within: the thread is left
    behind, a daemon, should it not come back)."""
    async def ask():
        from distributed.comm import connect
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        reply = _within(lambda: asyncio.run(asyncio.wait_for(ask(), timeout)), timeout + 2.0,
                        "taichi-sph-probe")
    except (_NoAnswer, asyncio.TimeoutError, TimeoutError):
        return f"none answered there within {timeout:g} s"
    except OSError as e:  # refused, unreachable, closed by the other end, timed out
        return f"no dask scheduler answered: {_short(e)}"
    except BaseException as e:  # noqa: BLE001 -- whatever a stranger sends us
        return f"what answered there does not speak dask's protocol: {_short(e)}"
    if isinstance(reply, dict) and reply.get("type") == "Scheduler":
        return None
    return f"what answered there is no dask scheduler: its identity is {str(reply)[:80]!r}"


def _short(e):
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text[:157] + '...' if len(text) > 160 else text}"


def _connect(address):
    """A Client of the scheduler at `address`, or SceneError naming --scheduler."""
    from distributed import Client
    allowed = "the address of a running dask scheduler"
    why = probe_scheduler(address, CONNECT_TIMEOUT)
    if why is not None:
        raise SceneError("--scheduler", address, f"{allowed} ({why})")
    try:
        return Client(address, timeout=CONNECT_TIMEOUT)
    except Exception as e:  # noqa: BLE001 -- it answered the probe, then not the client
        raise SceneError("--scheduler", address, f"{allowed} (it answered, then the client "
                         f"could not connect within {CONNECT_TIMEOUT:g} s: {_short(e)})"
                         ) from None


def worker_info():
    """(taichi-sph version, package folder) on a worker: it must import the package."""
    import taichi_sph
    return taichi_sph.__version__, os.path.dirname(taichi_sph.__file__)


@contextmanager
def engine(p):
    """A dask Client for Plan p (None for in-process), closed (and its LocalCluster with it)
    on leaving.  SceneError where the scheduler does not answer or no worker can run a case."""
    if p.kind == "none":
        yield None
        return
    cluster = None
    try:
        if p.kind == "local":
            from distributed import Client, LocalCluster
            # processes, not threads: one Taichi runtime per process; memory_limit 0: no
            # worker is killed for using more than its share (a case needs what it needs)
            cluster = LocalCluster(n_workers=p.workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, memory_limit=0,
                                   silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            client = _connect(p.address)
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise
    ok = False
    try:
        if p.kind == "address":
            _check_workers(client, p.address)
        yield client
        ok = True
    finally:
        if cluster is not None:  # our workers: Taichi's kernel cache written before closing
            _finish_workers(client, wait=None if ok else 10.0)
        client.close()
        if cluster is not None:
            cluster.close()


def _finish_workers(client, wait):
    """Finalise Taichi on each of our LocalCluster's workers in turn, so each writes its
    offline cache of compiled kernels while alive and alone: a worker terminated while
    writing it at exit leaves the cache's lock file behind, and every later Taichi process
    on the machine then compiles everything again (measured: setup 44 s against 1.3 s)."""
    try:
        for w in sorted(client.scheduler_info()["workers"]):
            client.run(_finish_taichi, wait, workers=[w])
    except Exception:  # noqa: BLE001 -- closing anyway
        pass


def _finish_taichi(wait=None):
    """On a worker: ti.reset() on its Taichi thread (Program.finalize writes the offline
    cache); `wait` seconds at most for a case still running there (then nothing)."""
    ex = _TAICHI["thread"]
    if ex is None or not _TAICHI.get("ours"):
        return False

    def finish():
        import taichi as ti
        ti.reset()
        _TAICHI["ours"] = False
    try:
        ex.submit(finish).result(timeout=wait)
    except concurrent.futures.TimeoutError:
        return False
    return True


def _check_workers(client, address):
    from ..version import __version__
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError):
        raise SceneError("--scheduler", address, f"a scheduler with at least one worker (none "
                         f"joined within {CONNECT_TIMEOUT:g} s)") from None
    try:
        info = _run_within(client, worker_info, WORKER_TIMEOUT)
    except _NoAnswer:
        raise SceneError("--scheduler", address, f"a cluster whose workers answer (they did "
                         f"not run taichi-sph's version check within {WORKER_TIMEOUT:g} s)"
                         ) from None
    except Exception as e:  # noqa: BLE001 -- the worker's import error, whatever it is
        raise SceneError("--scheduler", address, f"a cluster whose workers import taichi-sph "
                         f"({_short(e)})") from None
    bad = {w: v for w, (v, _) in info.items() if v != __version__}
    if bad:
        w, v = next(iter(bad.items()))
        raise SceneError("--scheduler", address, f"a cluster whose workers run taichi-sph "
                         f"{__version__} (worker {w} has {v})")


class _NoAnswer(Exception):
    """A call past its deadline (_within)."""


def _within(fn, timeout, name):
    """fn() under a deadline: its value, or what it raised, or _NoAnswer after `timeout`
    seconds.  fn runs on a daemon thread of its own, left behind should it not come back."""
    result = {}

    def go():
        try:
            result["value"] = fn()
        except BaseException as e:  # noqa: BLE001 -- raised again on the caller's thread
            result["error"] = e
    t = threading.Thread(target=go, name=name, daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive() or not result:
        raise _NoAnswer(f"no answer within {timeout:g} s")
    if "error" in result:
        raise result["error"]
    return result["value"]


def _run_within(client, fn, timeout):
    """client.run(fn) under a deadline: _NoAnswer after `timeout` seconds.  Client.run
    has no timeout of its own (distributed 2026.11: run(function, *args, workers, wait,
    nanny, on_error, **kwargs), the kwargs going to `fn`), and a worker that hangs in `fn`
    would hang the study (closing the client ends the thread left behind)."""
    return _within(lambda: client.run(fn), timeout, "taichi-sph-workers")


def _worker_threads():
    try:
        from distributed import get_worker
        w = get_worker()
    except (ImportError, ValueError):
        return 1
    state = getattr(w, "state", None)
    return int(getattr(state, "nthreads", None) or getattr(w, "nthreads", 1) or 1)


def _taichi_thread():
    """The worker process's Taichi thread (created once): Taichi creates fields and kernels
    only on the thread that initialised it, and a dask worker may run tasks on several."""
    with _LOCK:
        if _TAICHI["thread"] is None:
            _TAICHI["thread"] = concurrent.futures.ThreadPoolExecutor(
                1, thread_name_prefix="taichi-sph")
        return _TAICHI["thread"]


def _run_here(i, scene_name, settings, fixed, arch, repeat, threads):
    from ..core import runtime
    from .cases import build_case, run_row
    if runtime.initialised_arch() is not None and not _TAICHI.get("ours"):
        raise RuntimeError("Taichi was initialised in this dask worker before its first "
                           "study case, on another thread (a script that calls ts.init when "
                           "imported: a spawned worker imports it again; guard it with "
                           "if __name__ == '__main__')")
    runtime.init(arch, threads=threads if arch == "cpu" else None)
    _TAICHI["ours"] = True
    scene, metric, msgs = build_case(scene_name, settings, fixed)
    row = run_row(i, settings, scene, metric, msgs, arch, repeat)
    return row, metric.band


def run_remote(i, scene_name, settings, fixed, arch, repeat):
    """On a worker: case i of a study, built from its settings and run as in-process
    (cases.run_row); returns (row, the metric's band).  The cases of one worker process run
    one at a time on its Taichi thread, Taichi initialised once there on as many threads as
    the worker has (one in a LocalCluster)."""
    return _taichi_thread().submit(_run_here, i, scene_name, settings, fixed, arch, repeat,
                                   _worker_threads()).result()


# settings a compiled solver does not depend on (simulation.get_solver's key): cases that
# differ only in these (and in phase constants, water.c0 ...) share one worker's solver
RUNTIME_KEYS = frozenset({"cfl", "viscosity", "gravity", "gravity_ramp",
                          "background_pressure", "t_end", "output_interval"})


def solver_group(settings):
    """The settings of a case that its compiled solver depends on (delta: on or off)."""
    out = []
    for k, v in sorted(settings.items()):
        if k in RUNTIME_KEYS or "." in k:
            continue
        if k == "delta":
            v = v == "on" or (not isinstance(v, str) and v > 0)
        out.append((k, repr(v)))
    return tuple(out)


def estimated_cost(scene):
    """About particles x steps of a run (for the order the cases go out in): the particle
    estimate of the memory check times (t_end - t0) c0 / (cfl h_min)."""
    try:
        from ..scenes.seeding import estimate_particles
        from ..scenes.zones import finest
        c = max(ph.c0 for ph in scene.phases)
        steps = (scene.t_end - scene.start_time) * c / (scene.cfl * scene.h_factor
                                                         * finest(scene))
        return float(max(estimate_particles(scene), 1)) * max(steps, 1.0)
    except Exception:  # noqa: BLE001 -- an estimate only: equal costs then
        return 1.0


def placement(cases, n_slots):
    """Case indices for each of n_slots workers, in the order each runs them: the cases
    that share a solver (solver_group) kept together, a group split in halves while there
    are fewer groups than workers, the costliest first to the least loaded worker."""
    groups = {}
    for i, (c, scene, *_rest) in enumerate(cases):
        groups.setdefault(solver_group(c), []).append(i)
    cost = [estimated_cost(scene) for _c, scene, *_rest in cases]
    pieces = list(groups.values())

    def weight(p):
        return sum(cost[i] for i in p)
    while len(pieces) < n_slots:
        split = [p for p in pieces if len(p) > 1]
        if not split:
            break
        big = max(split, key=lambda p: (weight(p), -p[0]))
        pieces.remove(big)
        pieces += [big[:len(big) // 2], big[len(big) // 2:]]
    pieces.sort(key=lambda p: (-weight(p), p[0]))
    load, out = [0.0] * n_slots, [[] for _ in range(n_slots)]
    for p in pieces:
        w = min(range(n_slots), key=lambda k: (load[k], k))
        out[w] += p
        load[w] += weight(p)
    return out


REPLACE_AFTER = 5.0  # s: how often run_cases looks for cases placed on a worker now gone


def run_cases(client, scene_name, cases, fixed, arch, repeat, done):
    """Every case on the cluster; done(i, row, band) in the order they finish.  Each case
    goes to the worker placement() gives it, loosely (an idle worker may take it over).
    A case whose placed worker has left the cluster (died, or restarted by its nanny at a
    new address) and that no live worker has taken over (running it or next to) is
    submitted again once, without a placement:
    dask keeps a task restricted to a worker that is gone waiting ('no-worker') for a
    worker of that address, even a loose restriction once every worker has died
    (dask/distributed#7346), and the study would wait for ever.
    The first failure other than an unstable run (recorded in its row) cancels the rest
    and raises: a case whose workers died (dask's KilledWorker: it was on
    distributed.scheduler.allowed-failures + 1 workers that died, killed for the memory of
    a run or in a crash) as a SimulationError naming the run, one line from the CLI."""
    import asyncio
    import uuid
    from distributed import KilledWorker, wait
    from ..core.errors import SimulationError
    workers = sorted(client.scheduler_info()["workers"])
    token = uuid.uuid4().hex[:8]
    futures, placed = {}, {}  # future: case index; future: its worker (None: anywhere)

    def submit(i, w, key):
        fut = client.submit(run_remote, i, scene_name, cases[i][0], fixed, arch, repeat,
                            key=key, **(dict(workers=[w], allow_other_workers=True)
                                        if w else {}))
        futures[fut], placed[fut] = i, w
        return fut

    for w, idx in zip(workers, placement(cases, len(workers))):
        for i in idx:
            submit(i, w, f"taichi-sph-study-{token}-{i}")
    pending = set(futures)
    try:
        while pending:
            try:
                finished, pending = wait(pending, timeout=REPLACE_AFTER,
                                         return_when="FIRST_COMPLETED")
            except (TimeoutError, asyncio.TimeoutError):  # (the same class from 3.11)
                finished = set()
            for fut in finished:
                i = futures[fut]
                try:
                    row, band = fut.result()
                except KilledWorker as e:
                    what = ", ".join(f"{k}={v}" for k, v in cases[i][0].items())
                    raise SimulationError(f"run {i} of the study ({what}): the dask worker "
                                          f"process it was on died ({_short(e)}); the runs "
                                          f"that finished are written, the others "
                                          f"cancelled") from None
                done(i, row, band)
            alive = set(client.scheduler_info()["workers"])
            gone = [f for f in pending if placed[f] and placed[f] not in alive]
            # dask gives a loosely placed case to another worker while there is one: such a
            # case is processing there (running, or next), and is left to it; only one that
            # no worker holds (dask's no-worker state) is submitted again
            busy = ({k for keys in client.processing().values() for k in keys}
                    if gone else set())
            for fut in [f for f in gone if f.key not in busy and not f.done()]:
                pending.discard(fut)
                fut.cancel()
                pending.add(submit(futures[fut], None,
                                   f"taichi-sph-study-{token}-{futures[fut]}-again"))
    except BaseException:
        client.cancel(list(futures))
        raise
