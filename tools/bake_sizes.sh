#!/usr/bin/env bash
# Sizes, times, peak memory and errors of `exo bake`'s modes (the table in docs/gltf.md).
#   tools/bake_sizes.sh EXO CHARACTER.glb OUT_DIR [bake options...] [-- EVERY]
# Bakes CHARACTER in --mode dense, sparse, skin, and skin --skinning dqs with the options given
# (e.g. --animation Walk), each under /usr/bin/time -v, then compares every EVERY-th frame
# (default 1: all) of each bake posed by `exo pose` (LBS, its morph weights) with `exo pose` of
# the source at that frame's time (LBS; DQS for the dqs bake) and prints one line per mode:
#   mode bytes seconds peak_MiB largest_error largest_error/diagonal
set -euo pipefail
exo=$1 src=$2 out=$3
shift 3
opts=() every=1
while [ $# -gt 0 ]; do
  if [ "$1" = "--" ]; then every=$2; break; fi
  opts+=("$1"); shift
done
mkdir -p "$out"
fps=30 pose_opts=()  # the options without --fps, for exo pose
for ((i = 0; i < ${#opts[@]}; ++i)); do
  if [ "${opts[$i]}" = --fps ]; then fps=${opts[$((i + 1))]}; i=$((i + 1)); else pose_opts+=("${opts[$i]}"); fi
done
compare() {  # compare SRC.obj BAKED.obj: prints the largest distance and the diagonal
  python3 - "$1" "$2" <<'EOF'
import math, sys
def read(f):
    return [tuple(map(float, l.split()[1:4])) for l in open(f) if l.startswith('v ')]
a, b = read(sys.argv[1]), read(sys.argv[2])
assert len(a) == len(b) and a, (len(a), len(b))
lo = [min(c) for c in zip(*a)]; hi = [max(c) for c in zip(*a)]
print(max(math.dist(x, y) for x, y in zip(a, b)), math.dist(lo, hi))
EOF
}
for mode in dense sparse skin skin-dqs; do
  args=(--mode "${mode%-dqs}")
  pose=()
  if [ "$mode" = skin-dqs ]; then args+=(--skinning dqs); pose=(--skinning dqs); fi
  baked="$out/$mode.glb"
  /usr/bin/time -v "$exo" bake "$src" "${opts[@]}" "${args[@]}" -q -o "$baked" 2> "$out/$mode.time"
  frames=$(sed -n 's/.*baked \([0-9]*\) frames.*/\1/p' "$out/$mode.time")
  duration=$(sed -n 's/.*primitives (\([0-9.e+-]*\) s).*/\1/p' "$out/$mode.time")
  worst=0 diag=1
  for ((k = 0; k < frames; k += every)); do
    t=$(python3 -c "import struct; print('%.9g' % struct.unpack('f', struct.pack('f', min($k / $fps, $duration)))[0])")
    "$exo" pose "$src" "${pose_opts[@]}" "${pose[@]}" --time "$t" -o "$out/src.obj" 2>/dev/null
    "$exo" pose "$baked" "${pose_opts[@]}" --time "$t" -o "$out/baked.obj" 2>/dev/null
    read -r e d < <(compare "$out/src.obj" "$out/baked.obj")
    worst=$(python3 -c "print(max($worst, $e))") diag=$d
  done
  seconds=$(sed -n 's/.*Elapsed (wall clock) time (h:mm:ss or m:ss): //p' "$out/$mode.time" |
            awk -F: '{ s = 0; for (i = 1; i <= NF; ++i) s = s * 60 + $i; print s }')
  peak=$(sed -n 's/.*Maximum resident set size (kbytes): //p' "$out/$mode.time")
  printf '%-9s %11d bytes %7.2f s %7.1f MiB  error %.3g (%.2g of the diagonal)\n' "$mode" "$(stat -c %s "$baked")" \
    "$seconds" "$(python3 -c "print($peak / 1024)")" "$worst" "$(python3 -c "print($worst / $diag)")"
done
