#!/usr/bin/env python3
"""Coverage-guided fuzzing (atheris / libFuzzer) of the RPLIDAR stream parser and
the recording readers; see tools/fuzz_targets.py for the targets and contract.

    python tools/fuzz_run.py stream|mcap|db3|bag [libFuzzer args] [CORPUS_DIR ...]
    python tools/fuzz_run.py stream -max_total_time=3600 /tmp/corpus_stream   # long run
    python tools/fuzz_run.py mcap --mutation 2000 --seed 1                    # no atheris

Without a corpus directory the seeds of test/fuzz_corpus/<target> are copied to
a scratch directory (libFuzzer adds new coverage-increasing inputs there).
Any escaped exception, or a heap peak over the per-input budget, is a crash:
libFuzzer writes ``crash-<sha1>`` with the input and the exit code is non-zero.

The address space is capped at the current size + ``--budget-mb`` (default 512):
an allocation a damaged length field asks for then fails the way it would on a
small computer (MemoryError, which the readers must turn into RecordingDamaged)
instead of silently reserving gigabytes of untouched pages.
"""
from __future__ import annotations

import argparse
import resource
import shutil
import sys
import tempfile
import tracemalloc
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
sys.path.insert(0, str(TOOLS))


def cap_address_space(budget_mb: int) -> None:
    """RLIMIT_AS = current virtual size + budget."""
    status = Path("/proc/self/status").read_text()
    vm_kb = int(status.split("VmSize:")[1].split()[0])
    soft = vm_kb * 1024 + budget_mb * (1 << 20)
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (soft if hard == resource.RLIM_INFINITY else min(soft, hard), hard))


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("target", choices=("stream", "mcap", "db3", "bag"))
    ap.add_argument("--mutation", type=int, default=0, metavar="N",
                    help="run N inputs of the seeded mutation fuzzer instead of atheris")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget-mb", type=int, default=512)
    args, fuzzer_args = ap.parse_known_args(argv[1:])

    if args.mutation:
        import fuzz_targets
        for data in fuzz_targets.seeds(args.target):   # warm the caches (typestores, imports) outside the budget
            fuzz_targets.TARGETS[args.target](data)
        cap_address_space(args.budget_mb)
        n = fuzz_targets.mutation_run(args.target, args.mutation, args.seed)
        print(f"{args.target}: {n} mutated inputs, contract held")
        return 0

    import atheris
    with atheris.instrument_imports(include=["lidar_driver"]):
        import fuzz_targets
    if not any(not a.startswith("-") for a in fuzzer_args):
        scratch = Path(tempfile.mkdtemp(prefix=f"fuzz_{args.target}_"))
        for p in (fuzz_targets.CORPUS / args.target).iterdir():
            shutil.copy(p, scratch / p.name)
        fuzzer_args.append(str(scratch))
    target = fuzz_targets.TARGETS[args.target]
    for data in fuzz_targets.seeds(args.target):
        target(data)
    tracemalloc.start()
    one_input = fuzz_targets.checked(target, fuzz_targets.HEAP_CONTRACT[args.target])
    cap_address_space(args.budget_mb)
    atheris.Setup([argv[0], *fuzzer_args], one_input)
    atheris.Fuzz()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
