#!/usr/bin/env bash
# The study set of synthetic trials, and the accuracy harness on it.
#
#   scripts/study.sh make DIR         make the series in DIR (skips trials already there)
#   scripts/study.sh run DIR [OUT]    run the harness on them; the results to OUT
#                                     (default DIR/harness-COMMIT.txt) and stdout
#   scripts/study.sh compare A B      two results side by side, clip by clip
#   scripts/study.sh onestep DIR [OUT] each frame tracked one step from the truth
#                                     (tests/track.rs one_step_from_the_truth),
#                                     one line per clip and a total per gait
#
# The series are those the README's figures come from (6 s, 1280 x 720, noise on):
#   s1  seeds 11-18, both gaits at 0, 15, 30, 45 degrees (the harness's series 1)
#   s2  seeds 31-38, the same again
#   s3  seeds 51-54, sidewinding at 0-45 degrees
#   s4  seeds 61-64 helical rolling at 0-45 degrees, 65-66 sidewinding at 0 and 15
# Making them takes about 20 s a trial here (26 trials); a run of the harness on all
# four, about a minute. The samples are measured on every run as well.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
bin=$root/target/release/srs-track

synth() { # DIR GAIT SEED TILT
  local out=$1/$2-t$4
  [ -e "$out/video.mp4" ] && return 0
  "$bin" synth --gait "$2" --seed "$3" --tilt-deg "$4" --duration 6 --out "$out" --quiet
}

make_series() {
  local dir=$1 i tilt g
  (cd "$root" && cargo build --release --locked --quiet)
  mkdir -p "$dir"/s1 "$dir"/s2 "$dir"/s3 "$dir"/s4
  for series in s1:11 s2:31; do
    i=${series#*:}
    for tilt in 0 15 30 45; do
      for g in sidewinding helical-rolling; do
        synth "$dir/${series%:*}" $g $i $tilt
        i=$((i + 1))
      done
    done
  done
  i=51
  for tilt in 0 15 30 45; do synth "$dir/s3" sidewinding $i $tilt; i=$((i + 1)); done
  i=61
  for tilt in 0 15 30 45; do synth "$dir/s4" helical-rolling $i $tilt; i=$((i + 1)); done
  synth "$dir/s4" sidewinding 65 0
  synth "$dir/s4" sidewinding 66 15
}

# The track harness run on each series under DIR (the arguments after DIR go to
# the test binary), each line of its output led by the series' name and a space.
per_series() {
  local dir=$1 s
  shift
  for s in s1 s2 s3 s4; do
    [ -d "$dir/$s" ] || continue
    (cd "$root" && SRS_TRIALS=$dir/$s cargo test --release --locked --test track "$@" 2>&1) |
      sed "s|^|$s |" || true # a harness assertion that fails stops no run
  done
}

run_series() {
  local dir=$1 out=${2:-}
  [ -n "$out" ] || out=$dir/harness-$(git -C "$root" rev-parse --short HEAD).txt
  per_series "$dir" -- --include-ignored --skip one_step_from_the_truth \
    --skip appearance_at_the_truth --skip rest_at_the_truth --nocapture |
    grep -E '^s[0-9] [a-z-]+(-t[0-9]+)?: vx err' |
    sed -E "s|^(s[0-9]) ([a-z-]+-t[0-9]+):|\1/\2:|; s|^s[0-9] (sidewinding\|helical-rolling):|sample/\1:|" |
    sort -u > "$out" || true
  cat "$out"
  echo "wrote $out" >&2
}

# One line per clip: name, worst band (mm), swaps, counts equal (%), mode (true).
table() {
  awk '{
    name = $1; sub(/:$/, "", name)
    match($0, /band rms worst [0-9.]+/); worst = substr($0, RSTART + 15, RLENGTH - 15) * 10
    match($0, /swaps [0-9]+/); swaps = substr($0, RSTART + 6, RLENGTH - 6)
    match($0, /counts agree [0-9.]+/); counts = substr($0, RSTART + 13, RLENGTH - 13)
    match($0, /mode [^;]+/); mode = substr($0, RSTART + 5, RLENGTH - 5)
    printf "%s %.1f %s %s %s\n", name, worst, swaps, counts, mode
  }' "$1" | sed -E 's/Some\(([0-9]+)\) vs /\1\//; s/None vs /-\//' | sort
}

compare() {
  printf "%-28s %15s %11s %15s %9s\n" clip "worst band mm" swaps "counts %" "mode"
  join <(table "$1") <(table "$2") |
    awk '{ printf "%-28s %6.1f -> %5.1f %4d -> %3d %6.1f -> %5.1f %4s %4s\n",
      $1, $2, $6, $3, $7, $4, $8, $5, $9 }'
  # Per gait, over the clips in both runs: the worst bands' geometric mean, swaps
  # in all, the mean count agreement, clips within the issue's bounds (worst band
  # <= 2 mm; counts >= 90 %), contact modes right.
  echo
  join <(table "$1") <(table "$2") |
    awk '{
      g = ($1 ~ /helical/) ? "helical" : "sidewinding"
      n[g]++
      la[g] += log($2 > 0 ? $2 : 0.01); lb[g] += log($6 > 0 ? $6 : 0.01)
      sa[g] += $3; sb[g] += $7; ca[g] += $4; cb[g] += $8
      ba[g] += ($2 <= 2.0); bb[g] += ($6 <= 2.0)
      ka[g] += ($4 >= 90.0); kb[g] += ($8 >= 90.0)
      split($5, x, "/"); ma[g] += (x[1] == x[2]); split($9, y, "/"); mb[g] += (y[1] == y[2])
    }
    END {
      for (g in n) {
        printf "%-12s %2d clips: worst band geomean %.2f -> %.2f mm, within 2 mm %d -> %d; swaps %d -> %d; counts mean %.1f -> %.1f %%, >= 90 %% on %d -> %d; modes right %d -> %d\n",
          g, n[g], exp(la[g] / n[g]), exp(lb[g] / n[g]), ba[g], bb[g], sa[g], sb[g],
          ca[g] / n[g], cb[g] / n[g], ka[g], kb[g], ma[g], mb[g]
      }
    }' | sort
}

# Every frame of every trial tracked one step from the truth (a change to how one
# frame is processed, judged apart from the tracker's path through the frames
# before it); one line per clip, then per gait the band-frames more than 2 cm off
# and the swaps in all.
one_step() {
  local dir=$1 out=${2:-}
  [ -n "$out" ] || out=$dir/onestep-$(git -C "$root" rev-parse --short HEAD).txt
  per_series "$dir" one_step_from_the_truth -- --ignored --nocapture |
    grep -E '^s[0-9] one-step ' | sed -E 's|^(s[0-9]) one-step |\1/|' | sort > "$out" || true
  cat "$out"
  awk '{
      g = ($1 ~ /helical/) ? "helical" : "sidewinding"
      match($0, /over 2 cm [0-9]+/); over[g] += substr($0, RSTART + 10, RLENGTH - 10)
      match($0, /swaps [0-9]+/); swaps[g] += substr($0, RSTART + 6, RLENGTH - 6)
      n[g]++
    }
    END { for (g in n) printf "%-12s %2d clips: over 2 cm %d, swaps %d\n", g, n[g], over[g], swaps[g] }' \
    "$out" | sort
  echo "wrote $out" >&2
}

case ${1:-} in
  make) make_series "${2:?DIR}" ;;
  run) run_series "${2:?DIR}" "${3:-}" ;;
  compare) compare "${2:?A}" "${3:?B}" ;;
  onestep) one_step "${2:?DIR}" "${3:-}" ;;
  *) sed -n '2,11p' "$0" >&2; exit 2 ;;
esac
