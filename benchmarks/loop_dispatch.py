"""Benchmark: what one loop of a kernel costs on the CPU beyond its work, parallel (handed to
Taichi's thread pool) against serial (ti.loop_config(serialize=True)), which is why the
solver compiles its loops serial on one thread (core/runtime.py: serial_loops).

    python benchmarks/loop_dispatch.py [--threads 1] [--n 1531] [--repeats 2000]

Prints the time per launch of a kernel of 8 loops over n elements (each a += 1 or a *= 0.5),
parallel and serial, of the same kernel over 0 elements, and of a kernel with no loop (the
launch alone), in microseconds.  Figures, not tests.  docs/performance.md, "What the step
costs and what was done about it".

Bad arguments (--threads, --n or --repeats below 1) stop the script before Taichi starts:
one line naming the option, its value and what is allowed, exit code 2.
"""
import sys
import time

import taichi_sph as ts  # before taichi: it keeps Taichi's banner off stdout
import taichi as ti  # noqa: E402

from bench import Parser, check_count, refused  # benchmarks/

LOOPS = 8


def loops(a, serialize):
    """A kernel of LOOPS loops over a's first n elements, parallel or serial (the way the
    solver's loops are configured: ti.loop_config(serialize=...) before each)."""
    @ti.kernel
    def kernel(n: ti.i32):
        for k in ti.static(range(LOOPS)):
            ti.loop_config(serialize=serialize)
            for i in range(n):
                if ti.static(k % 2 == 0):
                    a[i] += 1.0
                else:
                    a[i] *= 0.5
    return kernel


def no_loop(a):
    @ti.kernel
    def kernel(n: ti.i32):
        a[0] += ti.cast(n, ti.f32)
    return kernel


def per_launch(fn, n, repeats):
    fn(n)
    ti.sync()
    t = time.perf_counter()
    for _ in range(repeats):
        fn(n)
    ti.sync()
    return (time.perf_counter() - t) / repeats * 1e6


def main(argv=None):
    ap = Parser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--n", type=int, default=1531)
    ap.add_argument("--repeats", type=int, default=2000)
    a = ap.parse_args(argv)
    check_count("--threads", a.threads)  # every argument before Taichi starts
    check_count("--n", a.n)
    check_count("--repeats", a.repeats)
    ts.init("cpu", threads=a.threads)
    field = ti.field(ti.f32, a.n)
    parallel, serial = loops(field, False), loops(field, True)
    print(f"# {LOOPS} loops per kernel, {a.threads} thread(s), us per launch")
    for name, fn, n in (("parallel", parallel, a.n), ("serial", serial, a.n),
                        ("parallel", parallel, 0), ("serial", serial, 0),
                        ("no loop", no_loop(field), 0)):
        print(f"{name:>9} over {n:>7} elements: {per_launch(fn, n, a.repeats):8.1f}")


if __name__ == "__main__":
    sys.exit(refused("loop_dispatch.py", main))
