#!/usr/bin/env python3
"""Instructions by source function, inlined code included (issue 8).

callgrind_annotate's per-function totals charge inlined code to the function it was
inlined into, so a kernel inlined into `factor_solve_env` hides there. This script
reads a callgrind output file (`positions: line`, the default), takes the self cost of
every source line of one file wherever it was inlined (the `fi=`/`fe=` records), and
charges each line to the `fn` it lies in (the nearest `fn` line above it; closures
count to their function). Lines the debug information does not place (line 0) are
shown as `?`.

    valgrind --tool=callgrind --callgrind-out-file=cg.out target/release/railflow run
    python3 scripts/bench/by_function.py cg.out src/powerflow/structured.rs [TOP]
"""
import collections
import re
import sys


def line_costs(cg_path, src_suffix):
    names = {}

    def name(record):
        m = re.match(r"\((\d+)\)(?: (.*))?", record)
        if not m:
            return record
        if m.group(2):
            names[m.group(1)] = m.group(2)
        return names.get(m.group(1), "?")

    cost = collections.Counter()
    fl = fi = None
    line = 0
    after_calls = False
    with open(cg_path) as f:
        for raw in f:
            rec = raw.rstrip("\n")
            if rec.startswith("fl="):
                fl = fi = name(rec[3:])
            elif rec.startswith(("fi=", "fe=")):
                fi = name(rec[3:])
            elif rec.startswith("fn="):
                fi = fl
            elif rec.startswith(("cfi=", "cfl=")):
                name(rec[4:])
            elif rec.startswith("calls="):
                # The next cost line is the call's inclusive cost, not self cost.
                after_calls = True
            else:
                m = re.match(r"([+-]?\d+|\*)\s+(\d+)", rec)
                if not m:
                    continue
                pos = m.group(1)
                if pos[0] in "+-":
                    line += int(pos)
                elif pos != "*":
                    line = int(pos)
                if after_calls:
                    after_calls = False
                elif fi is not None and fi.endswith(src_suffix):
                    cost[line] += int(m.group(2))
    return cost


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    cg_path, src = sys.argv[1], sys.argv[2]
    top = int(sys.argv[3]) if len(sys.argv) > 3 else 30
    cost = line_costs(cg_path, src)
    with open(src) as f:
        lines = f.read().split("\n")
    fn_re = re.compile(r"\s*(?:pub(?:\([a-z]+\))? )?(?:const )?(?:unsafe )?fn (\w+)")
    starts = [(i + 1, m.group(1)) for i, s in enumerate(lines) if (m := fn_re.match(s))]
    by_fn = collections.Counter()
    for ln, c in cost.items():
        owner = "?"
        for first, fname in starts:
            if first > ln:
                break
            owner = fname
        by_fn[owner if ln > 0 else "?"] += c
    total = sum(by_fn.values())
    print(f"{total:>15,} instructions in lines of {src}")
    for fname, c in by_fn.most_common(top):
        print(f"{c:>15,} {100 * c / total:5.1f} %  {fname}")


if __name__ == "__main__":
    main()
