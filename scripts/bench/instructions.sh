#!/usr/bin/env bash
# Instruction counts of the benchmarks (issue 8), for shared machines whose wall clock
# moves by tens of per cent between runs: callgrind counts the instructions executed,
# which do not depend on the load (the same binary and inputs give the same counts).
#
#   scripts/bench/instructions.sh             the power-flow steps, the dynamics step and
#                                             the reference study's peak hours
#   scripts/bench/instructions.sh --no-peak   without the peak hours (about 2 minutes less)
#   scripts/bench/instructions.sh --day       also the whole reference day (about 2 minutes
#                                             more: 20 G instructions under callgrind)
#   scripts/bench/instructions.sh --scaling   also the scaling series: trains on 20 km
#                                             (`scaling_20km`: 20, 100, 400, per train),
#                                             line length (`scaling_length_km`: 20 to 2000 km
#                                             at 2 trains per km, per km) and trains on 20 km
#                                             with an ideal return
#                                             (`scaling_20km_ideal_return`: 20 to 400);
#                                             about 12 minutes
#
# Prints the instructions of one timed iteration of the power-flow step benches (one
# step) and of `dynamics_step` (one train's run), and of the whole run of `railflow run`
# on the reference study from 07:00 to 09:00 (one thread). Needs valgrind (Debian:
# `apt-get install valgrind`) and python3.
set -euo pipefail
cd "$(dirname "$0")/../.."
peak=1
day=0
scaling=0
for arg in "$@"; do
    case "$arg" in
    --no-peak) peak=0 ;;
    --day) day=1 ;;
    --scaling) scaling=1 ;;
    *) echo "unknown option $arg (--no-peak, --day, --scaling)" >&2; exit 2 ;;
    esac
done
command -v valgrind >/dev/null || { echo "valgrind not found (apt-get install valgrind)" >&2; exit 1; }
command -v python3 >/dev/null || { echo "python3 not found" >&2; exit 1; }

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# The bench executables, as cargo reports them.
cargo bench --no-run --bench powerflow --bench simulation 2>"$work/build.log" || {
    cat "$work/build.log" >&2
    exit 1
}
exe() { sed -n "s|.*Executable benches/$1.rs (\(.*\))|\1|p" "$work/build.log" | tail -1; }
powerflow=$(exe powerflow)
simulation=$(exe simulation)

# Instructions of one timed iteration of bench FILTER in BINARY: the same bench under
# callgrind with 32 and with 96 samples of 10 iterations, collecting inside divan's
# timing loop; the difference is 640 iterations, the setup (identical in both) cancels.
count() { # NAME BINARY FILTER [PER UNITS]
    local n total=()
    for n in 32 96; do
        valgrind --tool=callgrind --callgrind-out-file="$work/cg" --toggle-collect='divan::benchmark::Bencher::bench*' \
            "$2" --bench "$3" --sample-count "$n" --sample-size 10 >/dev/null 2>"$work/cg.log"
        total+=("$(sed -n 's/.*Collected : \([0-9]*\)/\1/p' "$work/cg.log")")
    done
    printf '%-34s %s\n' "$1" "$(python3 -c "
d = (${total[1]} - ${total[0]}) / 640
per = '${4:-}'.split()
print(f'{d:,.0f}' + (f' ({d / int(per[0]):,.0f} per {per[1]})' if per else ''))")"
}

echo "instructions per timed iteration (callgrind), commit $(git rev-parse --short HEAD)"
for b in line_20km_40_trains line_100km_200_trains metro_line_32_trains; do
    count "$b" "$powerflow" "$b\$"
done
count "dynamics_step (a run of 164 steps)" "$simulation" "dynamics_step"
if [[ $scaling == 1 ]]; then
    # divan names an argument's bench NAME::ARG.
    for n in 20 100 400; do
        count "scaling_20km $n" "$powerflow" "scaling_20km::$n\$" "$n train"
    done
    for km in 20 100 500 1000 2000; do
        count "scaling_length_km $km" "$powerflow" "scaling_length_km::$km\$" "$km km"
    done
    for n in 20 40 100 400; do
        count "scaling_20km_ideal_return $n" "$powerflow" "scaling_20km_ideal_return::$n\$" "$n train"
    done
fi

# Instructions of a whole `railflow run` of STUDY on one thread.
whole_run() { # NAME STUDY
    RAYON_NUM_THREADS=1 valgrind --tool=callgrind --callgrind-out-file="$work/cg.run" \
        target/release/railflow run "$2" --out "$work/out" >/dev/null 2>"$work/run.log"
    local total
    total=$(sed -n 's/.*Collected : \([0-9]*\)/\1/p' "$work/run.log")
    printf '%-34s %s\n' "$1" "$(python3 -c "print(f'{$total:,} (whole run)')")"
}

if [[ $peak == 1 ]]; then
    cargo build --release --quiet
    python3 - "$work/peak.json" <<'EOF'
import json, os, sys
root = os.getcwd()
s = json.load(open("studies/metro_day.json"))
here = os.path.join(root, "studies")
for k in ("network", "timetable"):
    s[k] = os.path.join(here, s[k])
s["rolling_stock"] = {k: os.path.join(here, v) for k, v in s["rolling_stock"].items()}
s.pop("$schema", None)
s["start"], s["end"] = "07:00:00", "09:00:00"
json.dump(s, open(sys.argv[1], "w"))
EOF
    whole_run "peak hours 07:00-09:00" "$work/peak.json"
fi

if [[ $day == 1 ]]; then
    cargo build --release --quiet
    whole_run "the reference day" studies/metro_day.json
fi
